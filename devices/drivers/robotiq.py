"""Robotiq FT 300 in stream mode: ``robotiq-ft300://PORT``.

Facts from ../shared/PROTOCOLS.md (ros-industrial robotiq_ft_sensor): 19200 8N1, Modbus RTU,
slave 9. Set-up: stop any stream (0xFF bytes until the line is quiet > 80 ms), read the
serial number (function 3, register 510; taken as a 2-register big-endian u32, unconfirmed),
then function 16 writes register 410 = 0x0200 to start streaming (the device answers the
usual 8-byte function-16 echo). Stream frames, 16 bytes: ``20 4E | 6 x int16 LE | CRC LE``,
CRC-16/MODBUS over the first 14 bytes; forces raw/100 N, torques raw/1000 N·m. The FT 300's
rated range (±300 N, ±30 N·m) is the default ``spec``: int16 frames can carry up to 327 N.
"""

from __future__ import annotations

import struct
import time

import numpy as np

from devices.base import DeviceSpec, Option
from devices.checks import crc16_modbus, crc16_modbus_rows, le16
from devices.errors import HandshakeError
from devices.framing import FrameFormat
from devices.samples import Sample
from devices.serialdevice import SerialDevice
from devices.transport import SerialTransport

SLAVE = 9
HEADER = b"\x20\x4e"
FRAME_LEN = 16
SCALE = np.array([0.01, 0.01, 0.01, 0.001, 0.001, 0.001])
STREAM_REGISTER = 410
STREAM_VALUE = 0x0200
SERIAL_REGISTER = 510


def modbus(pdu: bytes) -> bytes:
    """A Modbus RTU frame for slave 9: address + pdu + CRC (LE)."""
    body = bytes([SLAVE]) + pdu
    return body + struct.pack("<H", crc16_modbus(body))


def start_stream_request() -> bytes:
    """``09 10 01 9A 00 01 02 02 00`` + CRC."""
    return modbus(struct.pack(">BHHBH", 16, STREAM_REGISTER, 1, 2, STREAM_VALUE))


def check_frames(frames: np.ndarray) -> np.ndarray:
    return crc16_modbus_rows(frames[:, :14]) == le16(frames[:, 14:16])


class RobotiqFT300Device(SerialDevice):
    scheme = "robotiq-ft300"
    kind = "force"
    description = "Robotiq FT 300 (Modbus RTU start, CRC-16/MODBUS stream frames)"
    BAUD = 19200
    DECODER = FrameFormat(HEADER, FRAME_LEN, check_frames)
    OPTIONS = (
        Option("timeout", float, 1.0, "seconds to wait for each Modbus answer", min=0.01),
    )
    SPEC = DeviceSpec(force_range=(300.0, 300.0, 300.0), torque_range=(30.0, 30.0, 30.0))

    def _stop_stream(self, transport: SerialTransport) -> None:
        deadline = time.monotonic() + max(1.0, self.options["timeout"])
        while time.monotonic() < deadline:
            transport.write(b"\xff" * 50)
            if not transport.read_exactly(1 << 16, 0.1):  # quiet for 100 ms (> 80 ms)
                return
        raise HandshakeError(f"{self.url}: the line never went quiet after the stop sequence")

    def _request(self, transport: SerialTransport, request: bytes, answer_len: int,
                 what: str) -> bytes:
        transport.write(request)
        got = transport.read_exactly(answer_len, self.options["timeout"])
        if len(got) != answer_len or got[0] != SLAVE or \
                struct.unpack("<H", got[-2:])[0] != crc16_modbus(got[:-2]):
            raise HandshakeError(
                f"{self.url}: no valid Modbus answer to {what} within "
                f"{self.options['timeout']:g} s (got {got.hex(' ') or 'nothing'}); is this a "
                f"Robotiq FT 300 at {self.options['baud']} baud?")
        if got[1] & 0x80:
            raise HandshakeError(f"{self.url}: {what}: Modbus exception code {got[2]}")
        return got

    def _handshake(self, transport: SerialTransport) -> None:
        self._stop_stream(transport)
        sn = self._request(transport, modbus(struct.pack(">BHH", 3, SERIAL_REGISTER, 2)), 9,
                           "read serial number (function 3, register 510)")
        self.info.serial = str(struct.unpack(">I", sn[3:7])[0])
        req = start_stream_request()
        echo = self._request(transport, req, 8, "start stream (function 16, register 410)")
        if echo[:6] != req[:6]:
            raise HandshakeError(f"{self.url}: unexpected answer {echo.hex(' ')} to start stream")
        self.info.model = "Robotiq FT 300"
        self.info.rate_hz = 100.0


    def _decode(self, data: bytes, t_arrival_ns: int) -> list[Sample]:
        frames = self.decoder.feed(data)
        if not frames.shape[0]:
            return []
        raw = np.ascontiguousarray(frames[:, 2:14]).view("<i2").astype(np.float64)
        return self.force_samples(raw * SCALE, t_arrival_ns)
