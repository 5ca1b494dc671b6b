"""Bota Systems serial F/T sensors, legacy serial protocol: ``bota://PORT``.

Facts from ../shared/PROTOCOLS.md (BOTAsys matlab and BotaSerialDriver sources): 460800 8N1;
ASCII set-up ``C`` -> ``r,0,C,0``, ``c,T,U,D,B`` -> ``r,0,c,0``, ``f,SINC,CHOP,FAST,FIR`` ->
``r,0,f,0``, ``R`` -> ``r,0,R,0`` (commands carry no terminator); then 37-byte frames
``AA | u16 status | 6 x f32 | u32 timestamp | f32 temperature | u16 CRC-16/X-25`` (LE, CRC
over the 34 bytes after the header). Status non-zero = sample not valid (bit0 app took too
long, bit1 over-range, bit2 invalid measurement, bit3 raw). Sample period = SINC x 1.953125e-5 s.
The timestamp unit is taken as microseconds (unconfirmed); it is reported as ``t_device``.
The default ``[spec]`` ranges are a sanity bound, not a datasheet: set your model's.
"""

from __future__ import annotations

import numpy as np

from devices.base import DeviceSpec, Option
from devices.checks import crc16_x25_rows, le16
from devices.errors import HandshakeError
from devices.framing import FrameFormat
from devices.samples import Sample
from devices.serialdevice import SerialDevice
from devices.transport import SerialTransport

HEADER = b"\xaa"
FRAME_LEN = 37
FRAME_DTYPE = np.dtype([("header", "u1"), ("status", "<u2"), ("ft", "<f4", (6,)),
                        ("timestamp", "<u4"), ("temperature", "<f4"), ("crc", "<u2")])
assert FRAME_DTYPE.itemsize == FRAME_LEN
BAUD_INDEX = {9600: 0, 57600: 1, 115200: 2, 230400: 3, 460800: 4}
SINC_PERIOD_S = 1.953125e-5
STATUS_BITS = {0: "app took too long", 1: "over-range", 2: "invalid measurement",
               3: "raw measurement"}


def check_frames(frames: np.ndarray) -> np.ndarray:
    """CRC-16/X-25 over bytes 1..34 against the LE u16 in bytes 35..36, for (N, 37)."""
    return crc16_x25_rows(frames[:, 1:35]) == le16(frames[:, 35:37])


def status_text(status: int) -> str:
    bits = [why for b, why in STATUS_BITS.items() if status & (1 << b)]
    return f"status 0x{status:04x}" + (f" ({', '.join(bits)})" if bits else "")


class BotaDevice(SerialDevice):
    scheme = "bota"
    kind = "force"
    description = "Bota Systems serial F/T sensor (binary frames, CRC-16/X-25)"
    BAUD = 460800
    DECODER = FrameFormat(HEADER, FRAME_LEN, check_frames)
    OPTIONS = (
        Option("sinc", int, 512, "SINC filter length (period = sinc x 19.53 us)", min=1,
               max=65535),
        Option("chop", int, 0, "CHOP filter enable", choices=(0, 1)),
        Option("fast", int, 0, "FAST mode enable", choices=(0, 1)),
        Option("fir_disable", int, 1, "FIR filter disable", choices=(0, 1)),
        Option("temp_comp", int, 0, "temperature compensation", choices=(0, 1)),
        Option("calibrated", int, 1, "1 calibrated SI output, 0 raw", choices=(0, 1)),
        Option("timeout", float, 1.0, "seconds to wait for each set-up answer", min=0.01),
    )
    SPEC = DeviceSpec(force_range=(2000.0, 2000.0, 2000.0), torque_range=(100.0, 100.0, 100.0))

    def _handshake(self, transport: SerialTransport) -> None:
        o = self.options
        baud_idx = BAUD_INDEX.get(o["baud"], 4)
        steps = [
            (b"C", b"r,0,C,0", "C (config mode)"),
            (f"c,{o['temp_comp']},{o['calibrated']},0,{baud_idx}".encode(), b"r,0,c,0",
             "c (communication set-up)"),
            (f"f,{o['sinc']},{o['chop']},{o['fast']},{o['fir_disable']}".encode(), b"r,0,f,0",
             "f (filter set-up)"),
            (b"R", b"r,0,R,0", "R (run)"),
        ]
        for cmd, answer, what in steps:
            transport.write(cmd)
            got = transport.read_until(answer, o["timeout"], max_bytes=1 << 20)
            if not got.endswith(answer):
                tail = got[-40:].decode("ascii", "replace").strip() or "nothing"
                raise HandshakeError(
                    f"{self.url}: no answer {answer.decode()!r} to {what} within "
                    f"{o['timeout']:g} s (got {tail!r}); is this a Bota serial sensor "
                    f"at {o['baud']} baud?")
        self.info.model = "Bota serial F/T"
        self.info.rate_hz = 1.0 / (o["sinc"] * SINC_PERIOD_S)


    def _decode(self, data: bytes, t_arrival_ns: int) -> list[Sample]:
        frames = self.decoder.feed(data)
        if not frames.shape[0]:
            return []
        rec = np.ascontiguousarray(frames).view(FRAME_DTYPE).reshape(-1)
        status = rec["status"]
        valid = status == 0
        reasons = None
        if not valid.all():
            reasons = [None if s == 0 else status_text(int(s)) for s in status.tolist()]
        extras = [{"status": s, "temperature": t}
                  for s, t in zip(status.tolist(), rec["temperature"].tolist(), strict=True)]
        return self.force_samples(rec["ft"].astype(np.float64), t_arrival_ns, valid=valid,
                                  reasons=reasons, t_device=rec["timestamp"] * 1e-6,
                                  extras=extras)
