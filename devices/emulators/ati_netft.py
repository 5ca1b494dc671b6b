"""ATI Net F/T emulator: RDT requests (start, stop, bias) and 36-byte records over UDP."""

from __future__ import annotations

import struct

from devices.drivers.ati_netft import CMD_BIAS, CMD_START, CMD_STOP
from devices.emulators.base import UdpEmulator, num


class NetFTEmulator(UdpEmulator):
    name = "ati-netft"
    FRAME_LEN = 36
    SUPPORTED_FAULTS = ("garbage", "truncate", "status", "range")

    def __init__(self, host: str = "127.0.0.1", port: int = 0, *,
                 counts_per_force: float = 1_000_000.0, counts_per_torque: float = 1_000_000.0,
                 **kw) -> None:
        kw.setdefault("rate_hz", 1000.0)
        super().__init__(host, port, **kw)
        self.cpf, self.cpt = counts_per_force, counts_per_torque
        self.bias = [0] * 6
        self.rdt_sequence = 0
        self.requests: list[int] = []

    def driver_query(self) -> str:
        return f"counts_per_force={num(self.cpf)}&counts_per_torque={num(self.cpt)}"

    def on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        if len(data) != 8:
            return
        header, command, count = struct.unpack(">HHI", data)
        if header != 0x1234:
            return
        self.requests.append(command)
        if command == CMD_START:
            self.client = addr
            self.remaining = count
            self.streaming = True
            if not self.auto_stream:  # scripted mode: one record proves the device is there
                for piece in self.script(["good"]):
                    self.send_chunk(piece)
        elif command == CMD_STOP:
            self.streaming = False
        elif command == CMD_BIAS:
            self.bias = self._counts(self.frame_index, 0.0)

    def _counts(self, i: int, t: float) -> list[int]:
        v = self.signal(i, t)
        return [round(x * self.cpf) for x in v[:3]] + [round(x * self.cpt) for x in v[3:]]

    def record(self, i: int, t: float, status: int = 0, big: bool = False) -> bytes:
        self.rdt_sequence += 1
        counts = [c - b for c, b in zip(self._counts(i, t), self.bias, strict=True)]
        if big:
            counts[2] = 2_000_000_000
        return struct.pack(">III6i", self.rdt_sequence, i, status, *counts)

    def encode(self, i: int, t: float) -> bytes:
        return self.record(i, t)

    def encode_fault(self, kind: str, i: int, t: float) -> bytes:
        if kind == "truncate":
            return self.record(i, t)[: self.rng.randint(1, 35)]
        if kind == "status":
            return self.record(i, t, status=0x80000001)
        return self.record(i, t, big=True)
