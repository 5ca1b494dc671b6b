// Board side of the interact "diy-handle" protocol, version 1.0 (docs/diy-handle.md).
//
// A Hapkit-style handle with 1 to 3 axes: each axis has a position sensor on an analog
// pin (a linear calibration turns ADC counts into metres) and a motor driven by a PWM pin
// plus a direction pin (a linear calibration turns newtons into duty). Buttons are
// digital pins to ground (INPUT_PULLUP). Edit the CONFIGURATION block for your board, upload
// it, and open it with:  interact devices read diy-handle:///dev/ttyACM0
//
// Frames: A5 | LEN | TYPE | SEQ | PAYLOAD[LEN] | CRC16 (LE), CRC-16/CCITT-FALSE over
// LEN..PAYLOAD. All numbers little-endian (AVR, ARM and ESP32 are little-endian, so the
// floats are copied as they are in memory).
//
// This file is part of the interact project (MIT licence).

#include <Arduino.h>

// ----------------------------------------------------------------- CONFIGURATION
#define DOF 1                                        // 1, 2 or 3 axes
static const uint8_t SENSOR_PIN[DOF] = {A0};         // analog input per axis
static const int SENSOR_ZERO[DOF] = {512};           // ADC counts at the centre
static const float METRES_PER_COUNT[DOF] = {0.0001f};  // sign sets the axis direction
static const uint8_t PWM_PIN[DOF] = {5};             // motor PWM per axis
static const uint8_t DIR_PIN[DOF] = {8};             // motor direction per axis
static const float NEWTONS_AT_FULL_DUTY[DOF] = {4.0f};  // force at analogWrite 255
static const uint8_t N_BUTTONS = 1;
static const uint8_t BUTTON_PIN[N_BUTTONS] = {2};
static const float MAX_FORCE = 4.0f;        // N, never exceeded
static const float MAX_STIFFNESS = 800.0f;  // N/m the host may render
static const float WORKSPACE_MIN[DOF] = {-0.05f};  // m
static const float WORKSPACE_MAX[DOF] = {0.05f};
static const unsigned long BAUD = 115200;   // 1000000 lets 3 axes stream at 1 kHz
static const uint16_t DEFAULT_RATE_HZ = 200;
static const uint16_t MAX_RATE_HZ = 1000;
static const char BOARD_NAME[] = "Hapkit (diy-handle sketch)";
static const float VELOCITY_CUTOFF_HZ = 30.0f;
// ----------------------------------------------------------------- END OF CONFIGURATION

static const uint8_t SYNC = 0xA5, MAX_PAYLOAD = 64;
static const uint8_t VERSION_MAJOR = 1, VERSION_MINOR = 0;
static const uint8_t T_HELLO = 0x01, T_START = 0x02, T_STOP = 0x03, T_FORCE = 0x10;
static const uint8_t T_HELLO_REPLY = 0x81, T_ACK = 0x8F, T_STATE = 0x90, T_ERROR = 0xEE;
static const uint8_t ST_WATCHDOG = 0x01, ST_SATURATED = 0x02;
static const unsigned long WATCHDOG_US = 100000UL;

static uint8_t txSeq = 0;
static int hostSeq = -1;  // last sequence number accepted from the host
static bool streaming = false;
static unsigned long periodUs = 1000000UL / DEFAULT_RATE_HZ;
static unsigned long lastStateUs = 0, lastForceUs = 0, lastSampleUs = 0;
static float force[DOF];
static float position[DOF], velocity[DOF];
static bool saturated = false;

// ----------------------------------------------------------------- CRC and framing
static uint16_t crc16(const uint8_t *data, uint8_t n, uint16_t crc) {
  for (uint8_t i = 0; i < n; i++) {
    crc ^= (uint16_t)data[i] << 8;
    for (uint8_t b = 0; b < 8; b++) {
      crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    }
  }
  return crc;
}

static void sendFrame(uint8_t type, const uint8_t *payload, uint8_t len) {
  uint8_t buf[MAX_PAYLOAD + 6];
  buf[0] = SYNC;
  buf[1] = len;
  buf[2] = type;
  buf[3] = txSeq++;
  memcpy(buf + 4, payload, len);
  uint16_t crc = crc16(buf + 1, len + 3, 0xFFFF);
  buf[4 + len] = crc & 0xFF;
  buf[5 + len] = crc >> 8;
  Serial.write(buf, len + 6);
}

static uint8_t put(uint8_t *p, uint8_t at, const void *v, uint8_t n) {
  memcpy(p + at, v, n);
  return at + n;
}

// ----------------------------------------------------------------- hardware
static void readSensors(unsigned long nowUs) {
  float dt = (nowUs - lastSampleUs) * 1e-6f;
  float alpha = dt > 0 ? dt / (dt + 1.0f / (6.2831853f * VELOCITY_CUTOFF_HZ)) : 0.0f;
  for (uint8_t i = 0; i < DOF; i++) {
    float x = (analogRead(SENSOR_PIN[i]) - SENSOR_ZERO[i]) * METRES_PER_COUNT[i];
    if (lastSampleUs != 0 && dt > 0) {
      velocity[i] += alpha * ((x - position[i]) / dt - velocity[i]);
    }
    position[i] = x;
  }
  lastSampleUs = nowUs;
}

static void writeMotors(bool watchdog) {
  float norm2 = 0;
  for (uint8_t i = 0; i < DOF; i++) norm2 += force[i] * force[i];
  float scale = 1.0f;
  saturated = norm2 > MAX_FORCE * MAX_FORCE;
  if (saturated) scale = MAX_FORCE / sqrt(norm2);
  for (uint8_t i = 0; i < DOF; i++) {
    float f = watchdog ? 0.0f : force[i] * scale;
    int duty = (int)(fabs(f) / NEWTONS_AT_FULL_DUTY[i] * 255.0f + 0.5f);
    if (duty > 255) duty = 255;
    digitalWrite(DIR_PIN[i], f >= 0 ? HIGH : LOW);
    analogWrite(PWM_PIN[i], duty);
  }
}

static uint16_t readButtons() {
  uint16_t mask = 0;
  for (uint8_t i = 0; i < N_BUTTONS; i++) {
    if (digitalRead(BUTTON_PIN[i]) == LOW) mask |= (uint16_t)1 << i;
  }
  return mask;
}

// ----------------------------------------------------------------- messages
static void sendHelloReply() {
  uint8_t p[MAX_PAYLOAD];
  uint8_t n = 0;
  uint8_t head[4] = {VERSION_MAJOR, VERSION_MINOR, DOF, N_BUTTONS};
  n = put(p, n, head, 4);
  n = put(p, n, &MAX_RATE_HZ, 2);
  n = put(p, n, &MAX_FORCE, 4);
  n = put(p, n, &MAX_STIFFNESS, 4);
  n = put(p, n, WORKSPACE_MIN, 4 * DOF);
  n = put(p, n, WORKSPACE_MAX, 4 * DOF);
  uint8_t name = strlen(BOARD_NAME);
  if (name > 32) name = 32;
  if (name > MAX_PAYLOAD - n) name = MAX_PAYLOAD - n;
  n = put(p, n, BOARD_NAME, name);
  sendFrame(T_HELLO_REPLY, p, n);
}

static void sendAck(uint8_t type, uint8_t result, uint16_t value) {
  uint8_t p[4] = {type, result, (uint8_t)(value & 0xFF), (uint8_t)(value >> 8)};
  sendFrame(T_ACK, p, 4);
}

static void sendState(unsigned long nowUs, bool watchdog) {
  uint8_t p[4 + 8 * DOF + 3];
  uint8_t n = put(p, 0, &nowUs, 4);
  n = put(p, n, position, 4 * DOF);
  n = put(p, n, velocity, 4 * DOF);
  uint16_t buttons = readButtons();
  n = put(p, n, &buttons, 2);
  p[n++] = (watchdog ? ST_WATCHDOG : 0) | (saturated ? ST_SATURATED : 0);
  sendFrame(T_STATE, p, n);
}

static void handle(uint8_t type, uint8_t seq, const uint8_t *p, uint8_t len) {
  if (hostSeq >= 0) {
    uint8_t gap = (uint8_t)(seq - (uint8_t)hostSeq);
    if (gap == 0 || gap >= 128) return;  // a duplicate or a stale frame: dropped
  }
  hostSeq = seq;
  if (type == T_HELLO) {
    sendHelloReply();
  } else if (type == T_START) {
    uint16_t rate = len >= 2 ? (uint16_t)(p[0] | (p[1] << 8)) : 0;
    if (rate == 0) rate = DEFAULT_RATE_HZ;
    if (rate > MAX_RATE_HZ) rate = MAX_RATE_HZ;
    periodUs = 1000000UL / rate;
    streaming = true;
    lastForceUs = micros();
    sendAck(T_START, 0, rate);
  } else if (type == T_STOP) {
    streaming = false;
    for (uint8_t i = 0; i < DOF; i++) force[i] = 0;
    writeMotors(true);
    sendAck(T_STOP, 0, 0);
  } else if (type == T_FORCE && len >= 4 * DOF) {
    memcpy(force, p, 4 * DOF);
    for (uint8_t i = 0; i < DOF; i++) {
      if (!(force[i] == force[i]) || isinf(force[i])) force[i] = 0;  // NaN or inf: none
    }
    lastForceUs = micros();
    writeMotors(false);
  }
}

// A byte-at-a-time frame receiver: sync, length, then the rest, then the CRC check.
static uint8_t rx[MAX_PAYLOAD + 6];
static uint8_t rxLen = 0;

static void receive(uint8_t b) {
  if (rxLen == 0 && b != SYNC) return;
  if (rxLen == 1 && b > MAX_PAYLOAD) {  // not a length: look for the next sync
    rxLen = 0;
    if (b == SYNC) rx[rxLen++] = b;
    return;
  }
  rx[rxLen++] = b;
  if (rxLen < 2 || rxLen < rx[1] + 6) return;
  uint8_t len = rx[1];
  uint16_t crc = rx[4 + len] | (rx[5 + len] << 8);
  if (crc == crc16(rx + 1, len + 3, 0xFFFF)) handle(rx[2], rx[3], rx + 4, len);
  rxLen = 0;
}

// ----------------------------------------------------------------- Arduino entry points
void setup() {
  for (uint8_t i = 0; i < DOF; i++) {
    pinMode(PWM_PIN[i], OUTPUT);
    pinMode(DIR_PIN[i], OUTPUT);
    force[i] = position[i] = velocity[i] = 0;
  }
  for (uint8_t i = 0; i < N_BUTTONS; i++) pinMode(BUTTON_PIN[i], INPUT_PULLUP);
  writeMotors(true);
  Serial.begin(BAUD);
}

void loop() {
  while (Serial.available() > 0) receive((uint8_t)Serial.read());
  unsigned long now = micros();
  bool watchdog = (now - lastForceUs) > WATCHDOG_US;
  if (watchdog) writeMotors(true);  // no force command for 100 ms: output off
  if (streaming && now - lastStateUs >= periodUs) {
    lastStateUs += periodUs;
    if (now - lastStateUs > 10 * periodUs) lastStateUs = now;  // fell behind: catch up
    readSensors(now);
    sendState(now, watchdog);
  }
}
