"""Robotiq FT 300 emulator: Modbus RTU (functions 3 and 16, slave 9), 0xFF stop, stream."""

from __future__ import annotations

import struct

from devices.checks import crc16_modbus
from devices.drivers.robotiq import (
    FRAME_LEN,
    SERIAL_REGISTER,
    SLAVE,
    STREAM_REGISTER,
    STREAM_VALUE,
    modbus,
)
from devices.emulators.base import PtyEmulator


def encode_frame(values: tuple[float, ...], crc_xor: int = 0) -> bytes:
    raw = [round(v * 100) for v in values[:3]] + [round(v * 1000) for v in values[3:]]
    raw = [max(-32768, min(32767, r)) for r in raw]
    body = b"\x20\x4e" + struct.pack("<6h", *raw)
    return body + struct.pack("<H", crc16_modbus(body) ^ crc_xor)


class RobotiqEmulator(PtyEmulator):
    name = "robotiq-ft300"
    FRAME_LEN = FRAME_LEN
    SUPPORTED_FAULTS = ("garbage", "bad_checksum", "truncate", "range")

    def __init__(self, link: str | None = None, *, serial_number: int = 12345678,
                 stream_at_boot: bool = True, **kw) -> None:
        kw.setdefault("rate_hz", 100.0)
        super().__init__(link, **kw)
        self.serial_number = serial_number
        self.stream_at_boot = stream_at_boot
        self._buf = b""
        self.registers: dict[int, int] = {
            SERIAL_REGISTER: serial_number >> 16, SERIAL_REGISTER + 1: serial_number & 0xFFFF}

    def on_boot(self) -> None:
        self.streaming = self.stream_at_boot  # the sensor streams after power-up

    def on_input(self, data: bytes) -> None:
        if self.streaming:
            if b"\xff" in data:
                self.streaming = False
                self._buf = b""
            return
        self._buf = (self._buf + data).lstrip(b"\xff")  # trailing stop bytes
        while len(self._buf) >= 8:
            if self._buf[0] != SLAVE:
                self._buf = self._buf[1:]
                continue
            func = self._buf[1]
            if func == 3:
                n = 8
            elif func == 16:
                if len(self._buf) < 7:
                    return
                n = 9 + self._buf[6]
            else:
                self._buf = self._buf[1:]
                continue
            if len(self._buf) < n:
                return
            req, self._buf = self._buf[:n], self._buf[n:]
            if struct.unpack("<H", req[-2:])[0] != crc16_modbus(req[:-2]):
                continue  # a real slave ignores frames with a bad CRC
            self._answer(req)

    def _answer(self, req: bytes) -> None:
        func = req[1]
        addr, qty = struct.unpack(">HH", req[2:6])
        if func == 3:
            regs = [self.registers.get(addr + k, 0) for k in range(qty)]
            self.send(modbus(struct.pack(">BB", 3, 2 * qty) + struct.pack(f">{qty}H", *regs)))
        else:
            values = struct.unpack(f">{qty}H", req[7:7 + 2 * qty])
            for k, v in enumerate(values):
                self.registers[addr + k] = v
            self.send(modbus(struct.pack(">BHH", 16, addr, qty)))
            if addr == STREAM_REGISTER and values[0] == STREAM_VALUE:
                self.streaming = True

    def encode(self, i: int, t: float) -> bytes:
        return encode_frame(self.signal(i, t))

    def encode_fault(self, kind: str, i: int, t: float) -> bytes:
        v = list(self.signal(i, t))
        if kind == "bad_checksum":
            return encode_frame(tuple(v), crc_xor=0x0F0F)
        if kind == "truncate":
            return encode_frame(tuple(v))[: self.rng.randint(1, FRAME_LEN - 1)]
        v[0] = 320.0  # range: above the rated 300 N, still fits an int16
        return encode_frame(tuple(v))
