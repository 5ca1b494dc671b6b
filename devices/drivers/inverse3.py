"""Haply Inverse3 over its USB serial port: ``inverse3://PORT`` (``/dev/ttyACM0``, ``COM3``).

The wire protocol is the one Haply's HardwareAPI speaks (checked byte for byte against the
PyPI package HaplyHardwareAPI 0.1.13 on a pty: tests/devices/test_inverse3.py runs it
against this project's emulator). Little-endian float32 everywhere:

- wake-up: host ``0A``; device ``0B`` + device id (u16) + model (u8) + hardware version
  (u8) + firmware version (u8) + a 16-byte UUID (21 bytes of payload).
- one haptic cycle: host ``2A`` + force x, y, z (N); device ``2B`` + position x, y, z (m) +
  velocity x, y, z (m/s). The host runs the loop (one request, one reply), ~1 kHz.
- the device may interleave notifications ``BA`` + kind (u8) + length (u8) + payload
  (newer firmware sends ``BA 02 02 ..`` heartbeats); they are skipped and counted.

The driver speaks it itself through pyserial rather than through HaplyHardwareAPI: that
library prints errors on stderr and returns zeros on a timeout or an unplugged device, so a
coupled loop could not tell "handle at the origin" from "handle gone". Here a missing reply
within ``silence`` s is a disconnect (force output zeroed first, the base reconnects).

Frames: Haply's device frame has z up; the vendor's samples put the workspace centre near
(0.019, -0.153, 0.151) m. Samples are in this project's handle frame (x right, y up, z
toward the user): (x, y, z) = (x_h, z_h, -y_h) - centred on ``origin`` (Haply frame, m).
That +y_h points away from the user is read from Haply's samples, not from a datasheet:
check the direction once with ``interact devices read`` and fix it in a device file's
``[mount]`` if it is mirrored. Limits are nominal figures (``[spec]`` overrides them).
"""

from __future__ import annotations

import struct
import time
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from devices.base import DeviceSpec, Option, UsbId
from devices.errors import DeviceOptionError, Disconnected, HandshakeError
from devices.samples import Sample
from devices.serialdevice import SerialDevice
from devices.transport import SerialTransport

WAKEUP, DEVICE_INFO = 0x0A, 0x0B
EE_FORCE, EE_STATE = 0x2A, 0x2B
NOTIFY = 0xBA
INFO_LEN, STATE_LEN = 21, 24
# Haply frame -> handle frame: handle = HAPLY_TO_HANDLE @ haply
HAPLY_TO_HANDLE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
DEFAULT_ORIGIN = "0.0186,-0.153,0.151"


@dataclass(frozen=True)
class DeviceInfoReply:
    device_id: int
    model: int
    hardware: int
    firmware: int
    uuid: bytes

    @classmethod
    def decode(cls, payload: bytes) -> DeviceInfoReply:
        dev, model, hw, fw = struct.unpack_from("<HBBB", payload)
        return cls(dev, model, hw, fw, bytes(payload[5:21]))

    def encode(self) -> bytes:
        return (bytes([DEVICE_INFO]) + struct.pack("<HBBB", self.device_id, self.model,
                                                   self.hardware, self.firmware)
                + self.uuid.ljust(16, b"\0")[:16])


def force_request(force: np.ndarray) -> bytes:
    return bytes([EE_FORCE]) + struct.pack("<3f", *np.asarray(force, float).tolist())


class ReplyParser:
    """Splits the device's byte stream into (code, payload) replies; skips notifications."""

    LENGTHS: ClassVar[dict[int, int]] = {DEVICE_INFO: INFO_LEN, EE_STATE: STATE_LEN}

    def __init__(self) -> None:
        self.buf = bytearray()
        self.notifications = 0
        self.skipped = 0  # runs of bytes that start no known reply
        self._skipping = False

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        self.buf += data
        out = []
        while self.buf:
            code = self.buf[0]
            if code == NOTIFY:
                if len(self.buf) < 3 or len(self.buf) < 3 + self.buf[2]:
                    break
                n = 3 + self.buf[2]
                del self.buf[:n]
                self.notifications += 1
                self._skipping = False
                continue
            need = self.LENGTHS.get(code)
            if need is None:
                del self.buf[0]
                self.skipped += not self._skipping
                self._skipping = True
                continue
            self._skipping = False
            if len(self.buf) < 1 + need:
                break
            out.append((code, bytes(self.buf[1:1 + need])))
            del self.buf[:1 + need]
        return out


class Inverse3Device(SerialDevice):
    scheme = "inverse3"
    kind = "handle"
    description = "Haply Inverse3 (USB serial, Haply's HardwareAPI protocol)"
    BAUD = 115200  # USB CDC: the rate is not used on the wire
    OPTIONS: ClassVar[tuple[Option, ...]] = (
        Option("origin", str, DEFAULT_ORIGIN, "workspace centre in Haply's frame (m, x,y,z), "
                                              "subtracted from every position"),
        Option("silence", float, 0.1, "seconds without a reply = disconnected (s)", min=0.005),
        Option("rate", float, 1000.0, "haptic loop rate (Hz)", min=10.0, max=4000.0),
    )
    # a Teensy's USB serial ids: other Teensy boards share them
    USB_IDS = (UsbId(0x16C0, 0x0483, "Haply Inverse3 (Teensy USB serial)"),)
    SPEC = DeviceSpec(max_force=8.0, max_stiffness=2000.0, max_damping=20.0,
                      workspace_radius=0.12, workspace_min=(-0.12, -0.12, -0.12),
                      workspace_max=(0.12, 0.12, 0.12))

    def __init__(self, target: str = "", **kw: Any) -> None:
        super().__init__(target, **kw)
        try:
            origin = [float(v) for v in self.options["origin"].split(",")]
        except ValueError:
            origin = []
        if len(origin) != 3:
            raise DeviceOptionError(f"{self.url}: option origin={self.options['origin']!r}: "
                                    "give x,y,z in metres")
        self.origin = np.array(origin)
        self.board: DeviceInfoReply | None = None
        self._parser = ReplyParser()
        self._force = np.zeros(3)  # Haply frame
        self._next = 0.0

    def _await(self, transport: SerialTransport, code: int, timeout: float) -> bytes | None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            data = transport.read_available()
            self.counters.bytes += len(data)
            for got, payload in self._parser.feed(data):
                if got == code:
                    return payload
        return None

    def _handshake(self, transport: SerialTransport) -> None:
        self._parser = ReplyParser()
        transport.reset_input()
        for _ in range(3):  # Haply's notes: the first wake-up after a plug may go unanswered
            transport.write(bytes([WAKEUP]))
            payload = self._await(transport, DEVICE_INFO, 0.5)
            if payload is not None:
                break
        else:
            raise HandshakeError(f"{self.url}: no answer to the wake-up command (0A): not an "
                                 "Inverse3, or ModemManager holds the port (see "
                                 "configs/udev/70-interact.rules)")
        self.board = DeviceInfoReply.decode(payload)
        self.info.model = f"Haply Inverse3 (model {self.board.model}, hw {self.board.hardware})"
        self.info.firmware = str(self.board.firmware)
        self.info.serial = self.board.uuid.hex() if any(self.board.uuid) else str(
            self.board.device_id)
        self.info.rate_hz = self.options["rate"]
        self._next = time.monotonic()

    def _new_decoder(self) -> ReplyParser:
        return self._parser

    def _read(self) -> list[Sample]:
        delay = self._next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        self._next = max(self._next + 1.0 / self.options["rate"], time.monotonic() - 0.05)
        force = self._force
        self.transport.write(force_request(force))
        payload = self._await(self.transport, EE_STATE, self.options["silence"])
        self.counters.resyncs += self._parser.skipped
        self._parser.skipped = 0
        if payload is None:
            raise Disconnected(f"no reply from the Inverse3 for {self.options['silence']:g} s")
        t_ns = self.clock.now_ns()
        self.counters.frames += 1
        vals = np.array(struct.unpack("<6f", payload))
        pos = HAPLY_TO_HANDLE @ (vals[:3] - self.origin)
        vel = HAPLY_TO_HANDLE @ vals[3:]
        return list(self.handle_samples(pos[None, :], t_ns, velocity=vel[None, :],
                                        force_command=(HAPLY_TO_HANDLE @ force)[None, :]))

    def _send_force(self, force: np.ndarray) -> None:
        self._force = HAPLY_TO_HANDLE.T @ np.asarray(force, float)  # one array: read whole

    def _disconnect(self) -> None:
        if self.transport.is_open:
            try:  # the reader has stopped: the zero goes out from here, then the close
                self.transport.write(force_request(np.zeros(3)))
            except Disconnected:
                pass
        super()._disconnect()
