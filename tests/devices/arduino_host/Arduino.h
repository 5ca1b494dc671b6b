// A host (Linux) stand-in for the few Arduino calls the diy_handle sketch uses, so the real
// sketch can be compiled with g++ and run against the real driver over a pty in the tests.
// Serial is a file descriptor; analog inputs follow a known signal; pin writes are logged.
#pragma once
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#define HIGH 1
#define LOW 0
#define INPUT 0
#define OUTPUT 1
#define INPUT_PULLUP 2
#define A0 14
#define A1 15
#define A2 16

unsigned long micros();
unsigned long millis();
int analogRead(uint8_t pin);
void analogWrite(uint8_t pin, int value);
void digitalWrite(uint8_t pin, uint8_t value);
int digitalRead(uint8_t pin);
void pinMode(uint8_t pin, uint8_t mode);

class HardwareSerial {
 public:
  void begin(unsigned long baud);
  int available();
  int read();
  size_t write(const uint8_t *data, size_t n);
  size_t write(uint8_t b) { return write(&b, 1); }
};
extern HardwareSerial Serial;
