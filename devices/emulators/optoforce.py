"""OptoForce DAQ emulator: the configuration packet and its acknowledgement, 3/6-axis frames."""

from __future__ import annotations

import struct

from devices.checks import sum16
from devices.drivers.optoforce import ACK, FRAME_LENS, HEADERS
from devices.emulators.base import PtyEmulator, num


def encode_frame(axes: int, counter: int, counts: list[int], status: int = 0,
                 sum_xor: int = 0) -> bytes:
    body = HEADERS[axes] + struct.pack(f">HH{axes}h", counter & 0xFFFF, status,
                                       *[max(-32768, min(32767, c)) for c in counts[:axes]])
    return body + struct.pack(">H", sum16(body) ^ sum_xor)


class OptoForceEmulator(PtyEmulator):
    name = "optoforce"
    SUPPORTED_FAULTS = ("garbage", "bad_checksum", "truncate", "status", "range")

    def __init__(self, link: str | None = None, *, axes: int = 3,
                 counts_per_n: float = 100.0, counts_per_nm: float = 1000.0,
                 stream_at_boot: bool = True, **kw) -> None:
        if axes not in FRAME_LENS:
            raise ValueError(f"axes={axes!r}: must be one of {', '.join(map(str, FRAME_LENS))}")
        kw.setdefault("rate_hz", 100.0)
        super().__init__(link, **kw)
        self.axes = axes
        self.FRAME_LEN = FRAME_LENS[axes]
        self.counts_per_n = counts_per_n
        self.counts_per_nm = counts_per_nm
        self.stream_at_boot = stream_at_boot
        self._buf = b""
        self.zero = [0] * 6

    def driver_query(self) -> str:
        return (f"axes={self.axes}&counts_per_n={num(self.counts_per_n)}"
                f"&counts_per_nm={num(self.counts_per_nm)}")

    def on_boot(self) -> None:
        self.streaming = self.stream_at_boot

    def on_input(self, data: bytes) -> None:
        self._buf += data
        while True:
            k = self._buf.find(b"\xaa\x00\x32\x03")
            if k < 0:
                self._buf = self._buf[-3:]
                return
            if len(self._buf) < k + 9:
                self._buf = self._buf[k:]
                return
            pkt, self._buf = self._buf[k:k + 9], self._buf[k + 9:]
            if struct.unpack(">H", pkt[7:9])[0] != sum16(pkt[:7]):
                continue
            speed, _filter, zero = pkt[4], pkt[5], pkt[6]
            if zero == 255:
                self.zero = self._counts(self.frame_index, 0.0)
            self.streaming = speed != 0
            if speed:
                self.rate_hz = 1000.0 / speed
            self.send(ACK)  # after the state: a driver back from its handshake sees it applied

    def _counts(self, i: int, t: float) -> list[int]:
        v = self.signal(i, t)
        return [round(x * self.counts_per_n) for x in v[:3]] + \
            [round(x * self.counts_per_nm) for x in v[3:]]

    def counts_at(self, i: int, t: float) -> list[int]:
        """What frame ``i`` carries: the signal in counts minus the zero point."""
        return [c - z for c, z in zip(self._counts(i, t), self.zero, strict=True)]

    def encode(self, i: int, t: float) -> bytes:
        return encode_frame(self.axes, i, self.counts_at(i, t))

    def encode_fault(self, kind: str, i: int, t: float) -> bytes:
        counts = self.counts_at(i, t)
        if kind == "bad_checksum":
            return encode_frame(self.axes, i, counts, sum_xor=0x0101)
        if kind == "truncate":
            return encode_frame(self.axes, i, counts)[: self.rng.randint(1, self.FRAME_LEN - 1)]
        if kind == "status":
            return encode_frame(self.axes, i, counts, status=0x0010)
        counts[0] = 32767  # range: full scale
        return encode_frame(self.axes, i, counts)
