"""An emulated Vernier GDX-FOR behind the fake hidapi: it parses the host's command frames
(reassembled from 63-byte report pieces), checks their checksum, answers each with the
reply the device gives (type, length, checksum, command and counter echo; multi-report
replies such as the 158-byte device info), and streams NORMAL_REAL32 measurement frames at
the period it was given. Frame layout: see ``devices.drivers.godirect``.

Faults for tests: :attr:`faults` maps a command id to what goes wrong with its next reply:
``"checksum"``, ``"counter"`` or ``"command"`` (that field is wrong), or ``"stale"`` (a
reply with a wrong counter echo first, then the right one); :attr:`muted` (goes silent: no
replies, no measurements, as a sensor whose cable was pulled while the host's HID node
stays), :meth:`unplug`, and
:meth:`inject_bad_measurement` (the next measurement frame with a wrong checksum).
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable

from devices.drivers.godirect import (
    CMD_AVAILABLE_MASK,
    CMD_DEFAULT_MASK,
    CMD_DEVICE_INFO,
    CMD_DISCONNECT,
    CMD_GET_STATUS,
    CMD_INIT,
    CMD_SENSOR_INFO,
    CMD_SET_PERIOD,
    CMD_START,
    CMD_STOP,
    COMMAND,
    INIT_PARAMS,
    INIT_REPLY,
    MEASUREMENT,
    NORMAL_REAL32,
    PID,
    REPLY,
    VID,
    WIDE_REAL32,
    checksum,
    frame_to_reports,
)
from devices.emulators.hidfake import FakeHidInterface

# sensor number -> (description, units, min, max, typical period us); the GDX-FOR's set
GDX_FOR_SENSORS: dict[int, tuple[str, str, float, float, int]] = {
    1: ("Force", "N", -50.0, 50.0, 10_000),
    2: ("X-axis acceleration", "m/s²", -160.0, 160.0, 10_000),
    3: ("Y-axis acceleration", "m/s²", -160.0, 160.0, 10_000),
    4: ("Z-axis acceleration", "m/s²", -160.0, 160.0, 10_000),
    5: ("X-axis gyro", "rad/s", -35.0, 35.0, 10_000),
    6: ("Y-axis gyro", "rad/s", -35.0, 35.0, 10_000),
    7: ("Z-axis gyro", "rad/s", -35.0, 35.0, 10_000),
}
MIN_PERIOD_US = 1_000


def default_signal(number: int, t: float) -> float:
    """What sensor ``number`` reads at time ``t``: a slow push on the force channel, gravity
    on Y and a little motion on the other axes."""
    if number == 1:
        return 4.0 + 3.0 * math.sin(2 * math.pi * 0.5 * t)
    if number == 3:
        return 9.81 + 0.2 * math.cos(2 * math.pi * 1.3 * t)
    return 0.1 * math.sin(2 * math.pi * (0.2 + 0.1 * number) * t)


def cstr(text: str, size: int) -> bytes:
    raw = text.encode("utf-8")[: size - 1]
    return raw + bytes(size - len(raw))


class GDXForEmulator(FakeHidInterface):
    def __init__(self, *, serial: str = "0F1000EMU", sensors: dict | None = None,
                 signal: Callable[[int, float], float] = default_signal,
                 path: bytes = b"emu-gdx:0", samples_per_frame: int = 1) -> None:
        super().__init__(vendor_id=VID, product_id=PID, path=path, serial=serial,
                         product="GDX-FOR", manufacturer="Vernier Software & Technology")
        self.sensors = dict(GDX_FOR_SENSORS if sensors is None else sensors)
        self.signal = signal
        self.samples_per_frame = samples_per_frame
        self.faults: dict[int, str] = {}
        self.muted = False
        self.commands: list[bytes] = []  # every well-formed command frame received
        self.bad_commands = 0
        self.sent_values: list[tuple[float, ...]] = []  # float32 values as streamed
        self._bad_measurements = 0
        self._host = bytearray()
        self._state_lock = threading.Lock()
        self.reset()

    def reset(self) -> None:
        self.streaming = False
        self.period_us = 10_000
        self.mask = 0
        self._k = 0
        self._seq = 0
        self._t0 = 0.0
        self._host.clear()

    def plug(self) -> None:
        super().plug()
        self.reset()

    # --- host -> device ----------------------------------------------------------------
    def on_write(self, data: bytes) -> None:
        if len(data) < 2 or data[0] != 0:
            return
        n = min(data[1], 63)
        self._host += data[2:2 + n]
        while len(self._host) >= 2 and len(self._host) >= self._host[1]:
            length = self._host[1]
            frame = bytes(self._host[:length])
            del self._host[:length]
            if frame[0] != COMMAND or length < 5 or checksum(frame) != frame[3]:
                self.bad_commands += 1  # the device ignores what it cannot read
                continue
            self.commands.append(frame)
            self._answer(frame)

    def _answer(self, frame: bytes) -> None:
        cmd, counter, params = frame[4], frame[2], frame[5:]
        kind = REPLY
        payload = b"\x00"
        if cmd == CMD_INIT:
            if params != INIT_PARAMS:
                return
            kind = INIT_REPLY
            with self._state_lock:
                self.reset()
        elif cmd == CMD_GET_STATUS:
            payload = struct.pack("<BBBBHBBHBB", 0, 0, 1, 9, 42, 2, 3, 7, 87, 0)
        elif cmd == CMD_DEVICE_INFO:
            payload = self.device_info()
        elif cmd == CMD_AVAILABLE_MASK:
            payload = struct.pack("<I", sum(1 << n for n in self.sensors))
        elif cmd == CMD_DEFAULT_MASK:
            payload = struct.pack("<I", 1 << min(self.sensors))
        elif cmd == CMD_SENSOR_INFO:
            payload = self.sensor_info(params[0] if params else 0)
        elif cmd == CMD_SET_PERIOD:
            period, = struct.unpack_from("<Q", params, 2)
            self.period_us = max(MIN_PERIOD_US, int(period))
        elif cmd == CMD_START:
            mask, = struct.unpack_from("<I", params, 2)
            with self._state_lock:
                self.mask = mask & sum(1 << n for n in self.sensors)
                self.streaming = True
                self._k = 0
                self._t0 = time.monotonic()
        elif cmd in (CMD_STOP, CMD_DISCONNECT):
            self.streaming = False
        else:
            payload = b"\x01"  # command not recognised
        self._reply(kind, cmd, counter, payload)

    def _reply(self, kind: int, cmd: int, counter: int, payload: bytes) -> None:
        fault = self.faults.pop(cmd, "")
        if fault == "stale":
            self._send_reply(kind, cmd, counter, payload, "counter")
            fault = ""
        self._send_reply(kind, cmd, counter, payload, fault)

    def _send_reply(self, kind: int, cmd: int, counter: int, payload: bytes, fault: str) -> None:
        frame = bytearray([kind, 6 + len(payload), 0x00, 0, cmd, counter]) + payload
        if fault == "counter":
            frame[5] = (counter + 1) & 0xFF
        if fault == "command":
            frame[4] = (cmd + 1) & 0xFF
        frame[3] = checksum(frame)
        if fault == "checksum":
            frame[3] ^= 0x5A
        if self.muted:
            return
        for report in frame_to_reports(bytes(frame), host=False):
            self.push(report)

    def device_info(self) -> bytes:
        """The 152-byte D2PIOGetDeviceInfoCmdResponse: a 158-byte reply over 3 reports."""
        serial = self.info["serial_number"]
        out = (cstr("GDX-FOR", 16) + cstr(serial, 16) + cstr(f"GDX-FOR {serial}", 32)
               + struct.pack("<HHBB", 0x08F7, 2024, 3, 14)
               + struct.pack("<BBHBBH", 1, 9, 42, 2, 3, 7) + bytes([0x11, 0x22, 0x33, 0x44,
                                                                    0x55, 0x66])
               + struct.pack("<I", 4096) + cstr("Go Direct Force and Acceleration", 64))
        assert len(out) == 152
        return out

    def sensor_info(self, n: int) -> bytes:
        if n not in self.sensors:
            return struct.pack("<bBI", n, 0, 0) + bytes(142)
        desc, units, lo, hi, typical = self.sensors[n]
        out = (struct.pack("<bBIBB", n, 0, 1000 + n, 0, 0) + cstr(desc, 60) + cstr(units, 32)
               + struct.pack("<3d", 0.01, lo, hi) + struct.pack("<I", MIN_PERIOD_US)
               + struct.pack("<Q", 100_000_000) + struct.pack("<3I", typical, MIN_PERIOD_US, 0))
        assert len(out) == 148
        return out

    # --- device -> host ----------------------------------------------------------------
    def inject_bad_measurement(self, count: int = 1) -> None:
        self._bad_measurements += count

    def _due(self) -> float:
        return self._t0 + (self._k + self.samples_per_frame) * self.period_us * 1e-6

    def next_report(self, timeout_s: float) -> bytes | None:
        deadline = time.monotonic() + timeout_s
        while True:
            if not self.muted:
                report = super().next_report(0.0)
                if report is not None:
                    return report
                if self.streaming and time.monotonic() >= self._due():
                    return self._measurement_reports()
            now = time.monotonic()
            if now >= deadline:
                return None
            wake = min(deadline, self._due()) if self.streaming and not self.muted else deadline
            time.sleep(max(0.0, min(wake - now, 0.002)))

    def _measurement_reports(self) -> bytes:
        with self._state_lock:
            numbers = [b for b in range(32) if self.mask >> b & 1]
            values: list[float] = []
            for _ in range(self.samples_per_frame):
                t = self._k * self.period_us * 1e-6
                row = tuple(float(struct.unpack("<f", struct.pack("<f", self.signal(n, t)))[0])
                            for n in numbers)
                self.sent_values.append(row)
                values += row
                self._k += 1
            wide = self.mask >= 1 << 16
            head = (struct.pack("<BI", WIDE_REAL32, self.mask) if wide
                    else struct.pack("<BH", NORMAL_REAL32, self.mask))
            body = head + bytes([self.samples_per_frame, 0]) + struct.pack(
                f"<{len(values)}f", *values)
            frame = bytearray([MEASUREMENT, 4 + len(body), self._seq, 0]) + body
            self._seq = (self._seq + 1) & 0xFF
            frame[3] = checksum(frame)
            if self._bad_measurements:
                self._bad_measurements -= 1
                frame[3] ^= 0xFF
                self.sent_values[-self.samples_per_frame:] = []
        reports = frame_to_reports(bytes(frame), host=False)
        for extra in reports[1:]:
            self.push(extra)
        return reports[0]
