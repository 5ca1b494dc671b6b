"""OptoForce / OnRobot OMD sensors over USB CDC: ``optoforce://PORT?axes=3|6``.

Facts from ../shared/PROTOCOLS.md (alknemeyer/optoforce, shadow-robot/optoforce):
1,000,000 baud 8N1, values big-endian. Configure with ``AA 00 32 03 speed filter zero`` +
u16 BE checksum (speed 1 = 1 kHz, 3 = 333 Hz, 10 = 100 Hz, 33 = 30 Hz, 100 = 10 Hz; filter
0 none ... 6 = 1.5 Hz; zero 255 = zero now); the sensor acknowledges ``AA 00 50 01 00 00 FB``.
Data frames: header | u16 counter | u16 status | int16 values | u16 checksum (16-bit sum of
all preceding bytes); 3 axes: 16 bytes, header ``AA 07 08 0A``; 6 axes: 22 bytes, header
``AA 07 08 10``. Counts to N and N·m come from each sensor's calibration sheet
(``counts_per_n``, ``counts_per_nm``: one number or one per axis). A non-zero status word
makes the sample invalid, and so does a saturated count (±32767); counter gaps are counted
as ``lost``.
"""

from __future__ import annotations

import struct

import numpy as np

from devices.base import DeviceSpec, Option, UsbId
from devices.checks import be16, sum16, sum16_rows
from devices.errors import DeviceOptionError, HandshakeError
from devices.framing import FrameDecoder, FrameFormat
from devices.samples import Sample
from devices.serialdevice import SerialDevice
from devices.transport import SerialTransport

HEADERS = {3: b"\xaa\x07\x08\x0a", 6: b"\xaa\x07\x08\x10"}
FRAME_LENS = {3: 16, 6: 22}
ACK = b"\xaa\x00\x50\x01\x00\x00\xfb"
SPEEDS = {1000: 1, 333: 3, 100: 10, 30: 33, 10: 100}  # rate (Hz) -> speed code
FILTERS = {0: 0, 500: 1, 150: 2, 50: 3, 15: 4, 5: 5, 1.5: 6}  # cut-off (Hz) -> code


def config_packet(speed: int, filt: int, zero: bool) -> bytes:
    body = bytes([0xAA, 0x00, 0x32, 0x03, speed, filt, 255 if zero else 0])
    return body + struct.pack(">H", sum16(body))


def check_frames(frames: np.ndarray) -> np.ndarray:
    return sum16_rows(frames[:, :-2]) == be16(frames[:, -2:])


def _per_axis(text: str, where: str, key: str) -> np.ndarray:
    try:
        vals = [float(v) for v in str(text).split(",")]
    except ValueError:
        vals = []
    if len(vals) not in (1, 3) or not all(v > 0 for v in vals):
        raise DeviceOptionError(f"{where}: option {key}={text!r}: one or three positive numbers")
    return np.broadcast_to(np.asarray(vals), (3,)).astype(float)


FORMATS = {axes: FrameFormat(HEADERS[axes], FRAME_LENS[axes], check_frames) for axes in (3, 6)}


class OptoForceDevice(SerialDevice):
    scheme = "optoforce"
    kind = "force"
    description = "OptoForce / OnRobot OMD 3- or 6-axis (USB CDC, checksummed BE frames)"
    USB_IDS = (UsbId(0x04D8, 0x000A, "OptoForce DAQ"),)
    BAUD = 1_000_000
    OPTIONS = (
        Option("axes", int, 3, "3-axis (force) or 6-axis (force + torque) sensor",
               choices=(3, 6)),
        Option("rate", int, 1000, "samples per second", choices=tuple(SPEEDS)),
        Option("filter", float, 15, "low-pass cut-off (Hz; 0 = none)", choices=tuple(FILTERS)),
        Option("zero", bool, False, "zero the sensor on the device at start"),
        Option("counts_per_n", str, "1", "counts per newton (sheet; 1 or 3 numbers)"),
        Option("counts_per_nm", str, "1", "counts per N·m (6-axis; 1 or 3 numbers)"),
        Option("timeout", float, 1.0, "seconds to wait for the acknowledgement", min=0.01),
    )
    SPEC = DeviceSpec()  # ranges: the sensor's sheet, in [spec]; saturation is always checked

    def __init__(self, target: str = "", **kw) -> None:
        super().__init__(target, **kw)
        o = self.options
        self.axes = o["axes"]
        self._per_count = np.zeros(6)
        self._per_count[:3] = 1.0 / _per_axis(o["counts_per_n"], self.url, "counts_per_n")
        self._per_count[3:] = 1.0 / _per_axis(o["counts_per_nm"], self.url, "counts_per_nm")
        self._last_counter: int | None = None

    def _handshake(self, transport: SerialTransport) -> None:
        o = self.options
        transport.write(config_packet(SPEEDS[o["rate"]], FILTERS[o["filter"]], o["zero"]))
        got = transport.read_until(ACK, o["timeout"], max_bytes=1 << 20)
        if not got.endswith(ACK):
            raise HandshakeError(
                f"{self.url}: no acknowledgement ({ACK.hex(' ')}) of the configuration within "
                f"{o['timeout']:g} s; is this an OptoForce DAQ at {o['baud']} baud?")
        self._last_counter = None
        self.info.model = f"OptoForce {self.axes}-axis"
        self.info.rate_hz = float(o["rate"])

    def _new_decoder(self) -> FrameDecoder:
        return FORMATS[self.axes].decoder(self.counters)  # the frames depend on ?axes=

    def _decode(self, data: bytes, t_arrival_ns: int) -> list[Sample]:
        frames = self.decoder.feed(data)
        n = frames.shape[0]
        if not n:
            return []
        counter = be16(frames[:, 4:6]).astype(np.int64)
        status = be16(frames[:, 6:8])
        values = np.ascontiguousarray(frames[:, 8:8 + 2 * self.axes]).view(">i2")
        raw = np.zeros((n, 6))
        raw[:, : self.axes] = values
        self._count_lost(counter)
        saturated = np.any((values >= 32767) | (values <= -32768), axis=1)
        valid = (status == 0) & ~saturated
        reasons = None if valid.all() else [
            None if ok else (f"status 0x{s:04x}" if s else "beyond sensor range (saturated)")
            for ok, s in zip(valid.tolist(), status.tolist(), strict=True)]
        extras = [{"counter": c, "status": s}
                  for c, s in zip(counter.tolist(), status.tolist(), strict=True)]
        return self.force_samples(raw * self._per_count, t_arrival_ns, valid=valid,
                                  reasons=reasons, extras=extras)

    def _count_lost(self, counter: np.ndarray) -> None:
        prev = self._last_counter
        seq = counter if prev is None else np.concatenate(([prev], counter))
        gaps = (np.diff(seq) - 1) % 65536
        self.counters.lost += int(gaps.sum())
        self._last_counter = int(counter[-1])
