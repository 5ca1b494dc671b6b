"""Vernier Go Direct sensors over USB HID, e.g. the GDX-FOR force sensor: ``godirect://[SERIAL]``.

Facts from ../shared/PROTOCOLS.md (VernierST godirect-js and GDXLib, BSD-3; godirect-py read
for facts only). No USB capture of a real GDX-FOR was seen: medium confidence, in particular
that measurement frames carry the same checksum as replies (``verify_measurements=0`` turns
that check off) and what reply byte 2 holds (ignored here).

- USB 08f7:0010, 64-byte unnumbered reports. Host -> device: ``[0x00 report id][n][n frame
  bytes][zero pad]``, n <= 63, longer frames in 63-byte pieces. Device -> host: byte 0 of
  each report is the count of frame bytes that follow; a frame longer than one report
  continues in the next ones (frame byte 1 is the frame's whole length).
- Command ``58 len counter checksum cmd params...``; reply ``98 len dev checksum cmd_echo
  counter_echo payload...`` (``B8`` for the INIT reply), measurement frames start with 0x20.
  The checksum is the 8-bit sum of every frame byte but byte 3. The rolling counter is 0xFF
  after INIT and decremented before each command, so INIT itself carries 0xFE:
  ``58 19 FE 3F 1A A5 4A 06 49 07 48 08 47 09 46 0A 45 0B 44 0C 43 0D 42 0E 41``.
  A reply with a wrong checksum, a wrong command echo or a wrong counter echo is rejected
  (counted) and the driver keeps waiting for the right one.
- Set-up: INIT, GET_STATUS, GET_DEVICE_INFO (order code, serial, name; can take seconds),
  GET_AVAILABLE_MASK, GET_DEFAULT_MASK, GET_SENSOR_INFO per available sensor, then
  SET_MEASUREMENT_PERIOD and START_MEASUREMENTS; STOP and DISCONNECT on close.
- Channels are chosen by GET_SENSOR_INFO's description and units, not by number: the force
  channel is the one described as force in newtons; acceleration channels (``X-axis
  acceleration`` ... in m/s^2) are enabled too (``accel=1``) and passed on in each sample's
  ``extras["acceleration"]`` ([ax, ay, az], m/s^2, the sensor's own axes).
- Measurement frames (byte 4): 0x06 NORMAL_REAL32 (u16 mask at 5, count at 7, floats from 9),
  0x07 WIDE_REAL32 (u32 mask at 5, count at 9, floats from 11), 0x08 single channel real32 /
  0x09 int32 (sensor at 6, count at 7, values from 8); values sample by sample, one per set
  mask bit in ascending sensor order, already in engineering units.
- Unplugging is not signalled: no measurement frame for ``silence`` s (1 s) is a disconnect.

The force is a scalar along the sensor's hook axis; the driver puts it on the sensor frame's
x axis (``force = (F, 0, 0)``), and a ``[mount]`` rotation turns that axis into the world or
body direction it acts along. Its ``t_device`` is the sample index times the period.
"""

from __future__ import annotations

import collections
import struct
import time
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from devices import hidio
from devices.base import Device, DeviceSpec, Option, UsbId
from devices.errors import DeviceError, DeviceOptionError, Disconnected, HandshakeError
from devices.samples import Sample

VID, PID = 0x08F7, 0x0010
CMD_GET_STATUS, CMD_START, CMD_STOP, CMD_INIT, CMD_SET_PERIOD = 0x10, 0x18, 0x19, 0x1A, 0x1B
CMD_SENSOR_INFO, CMD_AVAILABLE_MASK, CMD_DISCONNECT = 0x50, 0x51, 0x54
CMD_DEVICE_INFO, CMD_DEFAULT_MASK = 0x55, 0x56
COMMAND_NAMES = {CMD_GET_STATUS: "GET_STATUS", CMD_START: "START_MEASUREMENTS",
                 CMD_STOP: "STOP_MEASUREMENTS", CMD_INIT: "INIT",
                 CMD_SET_PERIOD: "SET_MEASUREMENT_PERIOD", CMD_SENSOR_INFO: "GET_SENSOR_INFO",
                 CMD_AVAILABLE_MASK: "GET_AVAILABLE_MASK", CMD_DISCONNECT: "DISCONNECT",
                 CMD_DEVICE_INFO: "GET_DEVICE_INFO", CMD_DEFAULT_MASK: "GET_DEFAULT_MASK"}
INIT_PARAMS = bytes.fromhex("a54a06490748084709460a450b440c430d420e41")
COMMAND, REPLY, INIT_REPLY, MEASUREMENT = 0x58, 0x98, 0xB8, 0x20
FRAME_TYPES = (REPLY, INIT_REPLY, MEASUREMENT)
NORMAL_REAL32, WIDE_REAL32, SINGLE_REAL32, SINGLE_INT32 = 0x06, 0x07, 0x08, 0x09
REPORT_SIZE = 64
PIECE = REPORT_SIZE - 1


def checksum(frame: bytes) -> int:
    """8-bit sum of all bytes of the frame except byte 3 (the checksum itself)."""
    n = frame[1]
    return (sum(frame[:n]) - frame[3]) & 0xFF


def command_frame(cmd: int, params: bytes, counter: int) -> bytes:
    """``58 len counter checksum cmd params``."""
    frame = bytearray([COMMAND, 5 + len(params), counter & 0xFF, 0, cmd]) + params
    frame[3] = checksum(frame)
    return bytes(frame)


def frame_to_reports(frame: bytes, *, host: bool) -> list[bytes]:
    """The HID reports carrying ``frame``: 63-byte pieces behind a count byte, zero padded;
    host->device reports start with report id 0 (what hidapi's write takes)."""
    out = []
    for k in range(0, len(frame), PIECE):
        piece = frame[k:k + PIECE]
        report = bytes([len(piece)]) + piece
        report += bytes(REPORT_SIZE - len(report))
        out.append((b"\x00" if host else b"") + report)
    return out


class FrameAssembler:
    """Reassembles frames from device->host reports and checks them.

    ``feed(report)`` returns the complete, well-formed frames; bytes that cannot start a
    frame are skipped (counted in ``resyncs``), a frame whose checksum fails is dropped
    (``checksum_errors``)."""

    def __init__(self, verify_measurements: bool = True) -> None:
        self.buf = bytearray()
        self.verify_measurements = verify_measurements
        self.checksum_errors = 0
        self.resyncs = 0

    def reset(self) -> None:
        self.buf.clear()

    def feed(self, report: bytes) -> list[bytes]:
        if not report:
            return []
        n = report[0] if 1 <= report[0] <= PIECE else PIECE
        self.buf += report[1:1 + n]
        frames = []
        buf = self.buf
        skipped = 0
        while buf:
            if buf[0] not in FRAME_TYPES:
                del buf[0]
                skipped += 1
                continue
            if len(buf) < 2:
                break
            length = buf[1]
            if length < 5:
                del buf[0]
                skipped += 1
                continue
            if len(buf) < length:
                break
            frame = bytes(buf[:length])
            del buf[:length]
            if skipped:
                self.resyncs += 1
                skipped = 0
            checked = frame[0] != MEASUREMENT or self.verify_measurements
            if checked and checksum(frame) != frame[3]:
                self.checksum_errors += 1
                continue
            frames.append(frame)
        if skipped:
            self.resyncs += 1
        return frames


def _cstr(raw: bytes) -> str:
    return raw.split(b"\x00", 1)[0].decode("utf-8", "replace").strip()


@dataclass(frozen=True)
class SensorInfo:
    """GET_SENSOR_INFO's answer (payload offsets in the docstring of the module)."""

    number: int
    sensor_id: int
    numeric_type: int  # 0 real64, 1 int32
    sampling_mode: int
    description: str
    units: str
    uncertainty: float
    min_value: float
    max_value: float
    min_period_us: int
    max_period_us: int
    typical_period_us: int
    granularity_us: int
    exclusion_mask: int

    @classmethod
    def parse(cls, p: bytes) -> SensorInfo:
        if len(p) < 148:
            raise ValueError(f"sensor info payload of {len(p)} bytes (need 148)")
        number, _spare, sensor_id, ntype, mode = struct.unpack_from("<bBIBB", p, 0)
        unc, lo, hi = struct.unpack_from("<3d", p, 100)
        min_p, = struct.unpack_from("<I", p, 124)
        max_p, = struct.unpack_from("<Q", p, 128)
        typ_p, gran, excl = struct.unpack_from("<3I", p, 136)
        return cls(number, sensor_id, ntype, mode, _cstr(p[8:68]), _cstr(p[68:100]), unc, lo,
                   hi, min_p, max_p, typ_p, gran, excl)

    @property
    def is_force(self) -> bool:
        return "force" in self.description.lower() and self.units.strip() == "N"

    @property
    def accel_axis(self) -> int | None:
        """0/1/2 for an X/Y/Z acceleration channel in m/s^2, else None."""
        d = self.description.lower()
        if "acceleration" not in d or not self.units.replace(" ", "").startswith("m/s"):
            return None
        for i, a in enumerate("xyz"):
            if d.startswith(a) or f"{a}-axis" in d or f" {a} " in f" {d} ":
                return i
        return None


@dataclass(frozen=True)
class GoDirectInfo:
    """GET_DEVICE_INFO's answer (D2PIOGetDeviceInfoCmdResponse, 152 bytes)."""

    order_code: str
    serial: str
    name: str
    firmware: str
    description: str

    @classmethod
    def parse(cls, p: bytes) -> GoDirectInfo:
        if len(p) < 64:
            raise ValueError(f"device info payload of {len(p)} bytes (need 64)")
        firmware = ""
        if len(p) >= 76:
            major, minor, build = struct.unpack_from("<BBH", p, 70)
            firmware = f"{major}.{minor}.{build}"
        desc = _cstr(p[88:152]) if len(p) >= 152 else ""
        return cls(_cstr(p[0:16]), _cstr(p[16:32]), _cstr(p[32:64]), firmware, desc)


def parse_measurement(frame: bytes, sensors: list[int]) -> tuple[list[int], np.ndarray]:
    """(sensor numbers, values (count, len(numbers))) of a measurement frame; ``sensors``
    is unused for masked frames (the mask says which), and names the single channel's
    number otherwise."""
    kind = frame[4]
    if kind in (NORMAL_REAL32, WIDE_REAL32):
        if kind == NORMAL_REAL32:
            mask, = struct.unpack_from("<H", frame, 5)
            count, start = frame[7], 9
        else:
            mask, = struct.unpack_from("<I", frame, 5)
            count, start = frame[9], 11
        numbers = [b for b in range(32) if mask >> b & 1]
        dtype = "<f4"
    elif kind in (SINGLE_REAL32, SINGLE_INT32):
        numbers = [frame[6]]
        count, start = frame[7], 8
        dtype = "<f4" if kind == SINGLE_REAL32 else "<i4"
    else:
        return [], np.zeros((0, 0))
    n = count * len(numbers)
    if start + 4 * n > len(frame):
        raise ValueError(f"measurement frame of {len(frame)} bytes cannot hold {n} values")
    values = np.frombuffer(frame, dtype, n, start).astype(np.float64)
    return numbers, values.reshape(count, len(numbers))


class GoDirectDevice(Device):
    scheme = "godirect"
    kind = "force"
    description = "Vernier Go Direct force sensor (GDX-FOR) over USB HID"
    USB_IDS = (UsbId(VID, PID, "Vernier Go Direct (e.g. GDX-FOR)"),)
    BUS = "hid"
    OPTIONS: ClassVar[tuple[Option, ...]] = (
        Option("emulate", bool, False, "talk to an emulated GDX-FOR behind a fake hidapi"),
        Option("rate", float, 0.0, "samples per second; 0 = the sensor's typical rate",
               min=0.0, max=10_000.0),
        Option("accel", bool, True, "also stream the acceleration channels (extras)"),
        Option("timeout", float, 1.0, "seconds to wait for each command's reply", min=0.01),
        Option("info_timeout", float, 5.0, "seconds to wait for GET_DEVICE_INFO", min=0.01),
        Option("silence", float, 1.0, "seconds without a measurement = disconnected",
               min=0.05),
        Option("verify_measurements", bool, True, "check measurement frames' checksums"),
    )
    SPEC = DeviceSpec(force_range=(50.0, 50.0, 50.0), torque_range=(0.0, 0.0, 0.0))

    def __init__(self, target: str = "", **kw: Any) -> None:
        super().__init__(target, **kw)
        self.serial = target.strip("/")
        self.fake: Any = None
        if self.options["emulate"]:
            from devices.emulators.godirect import GDXForEmulator
            from devices.emulators.hidfake import FakeHidApi

            self.emulator = GDXForEmulator()
            self.fake = FakeHidApi([self.emulator])
        self._dev: Any = None
        self._api: Any = None
        self.rejected: collections.Counter[str] = collections.Counter()
        self.sensors: dict[int, SensorInfo] = {}
        self.device_info: GoDirectInfo | None = None
        self._asm = FrameAssembler(self.options["verify_measurements"])
        self._counter = 0xFF
        self._order: list[int] = []
        self._force_no = 0
        self._accel_no: dict[int, int] = {}
        self._period_s = 0.01
        self._k = 0
        self._last_frame = 0.0

    # ------------------------------------------------------------------ commands
    def _write_frame(self, frame: bytes) -> None:
        for report in frame_to_reports(frame, host=True):
            hidio.write_report(self._dev, report)

    def _command(self, cmd: int, params: bytes = b"", timeout: float | None = None) -> bytes:
        """Send one command and wait for its reply; returns the reply payload."""
        self._counter = (self._counter - 1) & 0xFF
        counter = self._counter
        name = COMMAND_NAMES.get(cmd, f"0x{cmd:02X}")
        self._write_frame(command_frame(cmd, params, counter))
        wait = self.options["timeout"] if timeout is None else timeout
        deadline = time.monotonic() + wait
        before = dict(self.rejected)
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            report = hidio.read_report(self._dev, min(left, 0.05))
            c0 = self._asm.checksum_errors
            frames = self._asm.feed(report)
            self.rejected["checksum"] += self._asm.checksum_errors - c0
            self.counters.checksum_errors += self._asm.checksum_errors - c0
            for frame in frames:
                if frame[0] not in (REPLY, INIT_REPLY):
                    continue  # a measurement left over from an earlier session
                if len(frame) < 6 or frame[4] != cmd:
                    self.rejected["command"] += 1
                    continue
                if frame[5] != counter:
                    self.rejected["counter"] += 1
                    continue
                return frame[6:]
        why = [f"{v - before.get(k, 0)} with a wrong {k}" for k, v in self.rejected.items()
               if v > before.get(k, 0)]
        raise HandshakeError(f"{self.url}: no valid reply to {name} (counter 0x{counter:02X}) "
                             f"within {wait:g} s" + (f"; rejected: {', '.join(why)}" if why
                                                     else "; is it a Go Direct device?"))

    # ------------------------------------------------------------------ connection
    def _connect(self) -> None:
        if self._api is None:  # kept for reconnects
            self._api = hidio.hid_api(self.fake)
        api = self._api
        found = hidio.enumerate_ids(api, [(VID, PID)], self.serial)
        if not found:
            raise hidio.not_found(self.url, "Go Direct sensor", self.serial)
        info = found[0]
        self._dev = hidio.open_path(api, info, self.url)
        self.info.port = hidio.as_text(info["path"])
        try:
            self._setup()
        except BaseException:
            self._disconnect()
            raise

    def _setup(self) -> None:
        self._asm.reset()
        self._counter = 0xFF
        self._command(CMD_INIT, INIT_PARAMS)
        self._command(CMD_GET_STATUS)
        try:
            self.device_info = GoDirectInfo.parse(
                self._command(CMD_DEVICE_INFO, timeout=self.options["info_timeout"]))
        except ValueError as exc:
            raise HandshakeError(f"{self.url}: GET_DEVICE_INFO: {exc}") from None
        self.info.model = self.device_info.name or self.device_info.order_code
        self.info.serial = self.device_info.serial or None
        self.info.firmware = self.device_info.firmware or None
        available = struct.unpack_from("<I", self._command(CMD_AVAILABLE_MASK).ljust(4, b"\0"))[0]
        self._command(CMD_DEFAULT_MASK)
        self.sensors = {}
        for n in range(32):
            if available >> n & 1:
                try:
                    s = SensorInfo.parse(self._command(CMD_SENSOR_INFO, bytes([n])))
                except ValueError as exc:
                    raise HandshakeError(f"{self.url}: GET_SENSOR_INFO {n}: {exc}") from None
                if s.sensor_id:
                    self.sensors[n] = s
        self._choose_channels()
        self._command(CMD_SET_PERIOD, b"\xff\x00" + struct.pack("<Q", round(self._period_s * 1e6)))
        mask = sum(1 << n for n in self._order)
        self._command(CMD_START, b"\xff\x01" + struct.pack("<Iq", mask, 0))
        self._k = 0
        self._last_frame = time.monotonic()

    def _choose_channels(self) -> None:
        forces = [s for s in self.sensors.values() if s.is_force]
        if not forces:
            seen = "; ".join(f"{n}: {s.description} [{s.units}]" for n, s in self.sensors.items())
            raise HandshakeError(f"{self.url}: no force channel (a sensor described as force, "
                                 f"in N) among: {seen or 'none'}")
        force = forces[0]
        self._force_no = force.number
        self._accel_no = {}
        if self.options["accel"]:
            for s in self.sensors.values():
                axis = s.accel_axis
                if axis is not None and axis not in self._accel_no.values() \
                        and not (force.exclusion_mask >> s.number & 1):
                    self._accel_no[s.number] = axis
        self._order = sorted([self._force_no, *self._accel_no])
        chosen = [self.sensors[n] for n in self._order]
        rate = self.options["rate"]
        period_us = 1e6 / rate if rate else max(s.typical_period_us for s in chosen)
        lo = max(s.min_period_us for s in chosen)
        hi = min(s.max_period_us for s in chosen if s.max_period_us) if any(
            s.max_period_us for s in chosen) else float("inf")
        if not lo <= period_us <= hi:
            raise DeviceOptionError(f"{self.url}: option rate={rate:g}: the sensor takes "
                                    f"{1e6 / hi if hi != float('inf') else 0:g} to "
                                    f"{1e6 / lo if lo else float('inf'):g} samples/s")
        gran = force.granularity_us or 1
        period_us = max(lo, round(period_us / gran) * gran)
        self._period_s = period_us * 1e-6
        self.info.rate_hz = 1.0 / self._period_s
        r = max(abs(force.min_value), abs(force.max_value)) or 50.0
        self.info.spec = self.info.spec.updated({"force_range": (r, r, r)})

    def _disconnect(self) -> None:
        if self._dev is not None:
            for cmd, params in ((CMD_STOP, b"\xff\x00\xff\xff\xff\xff"), (CMD_DISCONNECT, b"")):
                try:
                    self._counter = (self._counter - 1) & 0xFF
                    self._write_frame(command_frame(cmd, params, self._counter))
                except (Disconnected, DeviceError):
                    break
        hidio.close_quietly(self._dev)
        self._dev = None

    # ------------------------------------------------------------------ streaming
    def _read(self) -> list[Sample]:
        report = hidio.read_report(self._dev, 0.05)
        now = time.monotonic()
        c0, r0 = self._asm.checksum_errors, self._asm.resyncs
        frames = self._asm.feed(report)
        self.counters.checksum_errors += self._asm.checksum_errors - c0
        self.counters.resyncs += self._asm.resyncs - r0
        self.counters.bytes += len(report)
        rows = []
        for frame in frames:
            if frame[0] != MEASUREMENT:
                continue
            try:
                numbers, values = parse_measurement(frame, self._order)
            except ValueError:
                self.counters.resyncs += 1
                continue
            if not numbers:
                continue
            self.counters.frames += 1
            if self._force_no not in numbers:
                continue
            rows.append((numbers, values))
        if rows:
            self._last_frame = now
            return self._samples(rows, self.clock.now_ns())
        if now - self._last_frame > self.options["silence"]:
            raise Disconnected(f"no measurement for {self.options['silence']:g} s")
        return []

    def _samples(self, rows: list[tuple[list[int], np.ndarray]], t_ns: int) -> list[Sample]:
        wrench, extras, t_dev = [], [], []
        for numbers, values in rows:
            fi = numbers.index(self._force_no)
            acc_cols = {axis: numbers.index(n) for n, axis in self._accel_no.items()
                        if n in numbers}
            for row in values:
                w = np.zeros(6)
                w[0] = row[fi]
                wrench.append(w)
                ex: dict[str, Any] = {"sample": self._k}
                if acc_cols:
                    acc = [float(row[acc_cols[a]]) if a in acc_cols else float("nan")
                           for a in range(3)]
                    ex["acceleration"] = acc
                extras.append(ex)
                t_dev.append(self._k * self._period_s)
                self._k += 1
        return list(self.force_samples(np.array(wrench), t_ns, t_device=t_dev, extras=extras))
