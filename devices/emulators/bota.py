"""Bota serial F/T sensor emulator: the ASCII set-up, then 37-byte CRC-16/X-25 frames."""

from __future__ import annotations

import re
import struct

from devices.checks import crc16_x25
from devices.drivers.bota import FRAME_LEN, SINC_PERIOD_S
from devices.emulators.base import PtyEmulator

_COMMANDS = re.compile(rb"C|R|c,([01]),([01]),([01]),([0-9])|f,(\d+),([01]),([01]),([01])")


def encode_frame(values: tuple[float, ...], status: int = 0, timestamp: int = 0,
                 temperature: float = 25.0, crc_xor: int = 0) -> bytes:
    """One frame; ``crc_xor`` != 0 corrupts the CRC."""
    body = struct.pack("<H6fIf", status, *values, timestamp & 0xFFFFFFFF, temperature)
    return b"\xaa" + body + struct.pack("<H", crc16_x25(body) ^ crc_xor)


class BotaEmulator(PtyEmulator):
    name = "bota"
    FRAME_LEN = FRAME_LEN
    SUPPORTED_FAULTS = ("garbage", "bad_checksum", "truncate", "status", "nan", "range")

    def __init__(self, link: str | None = None, *, stream_at_boot: bool = False, **kw) -> None:
        kw.setdefault("rate_hz", 1.0 / (512 * SINC_PERIOD_S))
        super().__init__(link, **kw)
        self.stream_at_boot = stream_at_boot
        self._buf = b""
        self.config: dict[str, int] = {}

    def on_boot(self) -> None:
        self.send(b"App Init\r\n")
        self.streaming = self.stream_at_boot

    def on_input(self, data: bytes) -> None:
        self._buf += data
        while True:
            m = _COMMANDS.search(self._buf)
            if not m:
                self._buf = self._buf[-32:]
                return
            self._buf = self._buf[m.end():]
            cmd = m.group(0)[:1]
            if cmd == b"C":
                self.streaming = False
            elif cmd == b"c":
                self.config.update(temp_comp=int(m.group(1)), calibrated=int(m.group(2)),
                                   csv=int(m.group(3)), baud=int(m.group(4)))
            elif cmd == b"f":
                self.config.update(sinc=int(m.group(5)))
                self.rate_hz = 1.0 / (int(m.group(5)) * SINC_PERIOD_S)
            self.send(b"r,0," + cmd + b",0\r\n")
            if cmd == b"R":
                self.streaming = True

    def _timestamp(self, t: float) -> int:
        return int(t * 1e6)

    def encode(self, i: int, t: float) -> bytes:
        return encode_frame(self.signal(i, t), timestamp=self._timestamp(t))

    def encode_fault(self, kind: str, i: int, t: float) -> bytes:
        v = list(self.signal(i, t))
        ts = self._timestamp(t)
        if kind == "bad_checksum":
            return encode_frame(tuple(v), timestamp=ts, crc_xor=0x5A5A)
        if kind == "truncate":
            return encode_frame(tuple(v), timestamp=ts)[: self.rng.randint(1, FRAME_LEN - 1)]
        if kind == "status":
            return encode_frame(tuple(v), status=0x0004, timestamp=ts)
        if kind == "nan":  # NaN or an infinity in one channel
            v[self.rng.randrange(6)] = self.rng.choice((float("nan"), float("inf"), -float("inf")))
        elif kind == "range":
            v[2] = 1.0e5
        return encode_frame(tuple(v), timestamp=ts)
