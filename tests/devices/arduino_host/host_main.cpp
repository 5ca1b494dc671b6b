// main() for the host build of the diy_handle sketch: Serial on the fd given as argv[1],
// A0 reads 512 + 100 sin(2 pi 0.5 t) counts, pin 2 reads LOW (pressed) when PRESSED=1,
// and every change of a PWM duty or direction pin is printed to stderr ("pwm 5 128").
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include <unistd.h>

#include "Arduino.h"

void setup();
void loop();

static int fd = -1;
static unsigned char inbuf[4096];
static int inlen = 0, inpos = 0;
static int pwm[64], dir[64];
static struct timespec t0;

static double now_s() {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (t.tv_sec - t0.tv_sec) + (t.tv_nsec - t0.tv_nsec) * 1e-9;
}

unsigned long micros() { return (unsigned long)(now_s() * 1e6); }
unsigned long millis() { return (unsigned long)(now_s() * 1e3); }
int analogRead(uint8_t pin) {
  return pin == A0 ? 512 + (int)lround(100.0 * sin(2 * M_PI * 0.5 * now_s())) : 512;
}
void analogWrite(uint8_t pin, int value) {
  if (pwm[pin] != value) fprintf(stderr, "pwm %d %d\n", pin, value);
  pwm[pin] = value;
}
void digitalWrite(uint8_t pin, uint8_t value) {
  if (dir[pin] != value) fprintf(stderr, "dir %d %d\n", pin, value);
  dir[pin] = value;
}
int digitalRead(uint8_t pin) {
  const char *p = getenv("PRESSED");
  return (pin == 2 && p && p[0] == '1') ? LOW : HIGH;
}
void pinMode(uint8_t, uint8_t) {}

void HardwareSerial::begin(unsigned long) {}
int HardwareSerial::available() {
  if (inpos >= inlen) {
    ssize_t n = ::read(fd, inbuf, sizeof inbuf);
    inlen = n > 0 ? (int)n : 0;
    inpos = 0;
  }
  return inlen - inpos;
}
int HardwareSerial::read() { return available() > 0 ? inbuf[inpos++] : -1; }
size_t HardwareSerial::write(const uint8_t *data, size_t n) {
  size_t done = 0;
  while (done < n) {
    ssize_t k = ::write(fd, data + done, n - done);
    if (k > 0) done += (size_t)k;
    else if (errno != EAGAIN) break;
  }
  return done;
}
HardwareSerial Serial;

int main(int argc, char **argv) {
  if (argc < 2) return 2;
  fd = atoi(argv[1]);
  fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
  setvbuf(stderr, NULL, _IOLBF, 0);
  for (int i = 0; i < 64; i++) pwm[i] = dir[i] = -1;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  setup();
  struct timespec pause = {0, 100000};
  for (;;) {
    loop();
    nanosleep(&pause, NULL);
  }
}
