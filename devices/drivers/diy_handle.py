"""DIY haptic handles (Hapkit-style 1- to 3-DoF boards) over serial: ``diy-handle://PORT``.

The protocol is this project's own, open and small; ``docs/diy-handle.md`` specifies it and
``devices/firmware/diy_handle/diy_handle.ino`` implements the board side. In short: frames
``A5 | LEN | TYPE | SEQ | PAYLOAD[LEN] | CRC16 LE`` with CRC-16/CCITT-FALSE (poly 0x1021,
init 0xFFFF, no reflection; "123456789" -> 0x29B1) over LEN..PAYLOAD, little-endian fields.
The host sends HELLO (its protocol version) and the board answers with its version, DoF,
limits and name; START(rate) is acknowledged and starts STATE frames (board time,
position, velocity, buttons, status); FORCE frames carry the force to render, and the
board zeroes its output by itself when they stop coming for 100 ms.

Each side numbers its frames (SEQ, +1 per frame, mod 256). The driver drops a STATE frame
whose SEQ is not newer than the last one (a duplicate or a stale frame: counted in
:attr:`DIYHandleDevice.stale`) and counts skipped numbers as ``lost``. A frame with a bad CRC
is dropped (``checksum_errors``); bytes that do not start a frame are skipped (``resyncs``).
No STATE frame for ``silence`` s is a disconnect (the port may stay open, e.g. a board that
hung): the driver sends a zero FORCE first.

Axes: a 1-DoF board moves along x, 2-DoF along x and y, 3-DoF along x, y, z of the board's
own frame; a device file's ``[mount]`` turns them into the world's.
"""

from __future__ import annotations

import struct
import threading
import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from devices.base import DeviceSpec, Option
from devices.errors import Disconnected, HandshakeError
from devices.samples import Sample
from devices.serialdevice import SerialDevice
from devices.transport import SerialTransport

SYNC = 0xA5
MAX_PAYLOAD = 64
PROTOCOL_VERSION = (1, 0)
HELLO, START, STOP, FORCE = 0x01, 0x02, 0x03, 0x10
HELLO_REPLY, ACK, STATE, ERROR = 0x81, 0x8F, 0x90, 0xEE
TYPE_NAMES = {HELLO: "HELLO", START: "START", STOP: "STOP", FORCE: "FORCE",
              HELLO_REPLY: "HELLO_REPLY", ACK: "ACK", STATE: "STATE", ERROR: "ERROR"}
STATUS_WATCHDOG, STATUS_SATURATED, STATUS_FAULT = 0x01, 0x02, 0x04


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) if c & 0x8000 else c << 1
        table.append(c & 0xFFFF)
    return table


_CRC_TABLE = _crc_table()


def crc16_ccitt(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, MSB first, no final xor)."""
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[(crc >> 8) ^ b]
    return crc


def encode_frame(kind: int, seq: int, payload: bytes = b"") -> bytes:
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes (at most {MAX_PAYLOAD})")
    body = bytes([len(payload), kind, seq & 0xFF]) + payload
    return bytes([SYNC]) + body + struct.pack("<H", crc16_ccitt(body))


@dataclass(frozen=True)
class Frame:
    kind: int
    seq: int
    payload: bytes


class FrameParser:
    """Finds frames in a byte stream: resynchronises on the sync byte, checks the CRC.

    A frame whose CRC fails counts once in ``checksum_errors``; the bytes it spans are then
    searched again for a sync byte (its length byte may have been hit) without counting
    them again. Other skipped bytes count as one ``resyncs`` per run."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.checksum_errors = 0
        self.resyncs = 0
        self._shadow = 0  # bytes left of the last frame that failed its CRC
        self._skipping = False

    def _skip(self, n: int) -> None:
        del self.buf[:n]
        outside = n - min(n, self._shadow)
        self._shadow = max(self._shadow - n, 0)
        if outside:
            self._skipping = True

    def _end_run(self) -> None:
        if self._skipping:
            self.resyncs += 1
            self._skipping = False

    def feed(self, data: bytes) -> list[Frame]:
        buf = self.buf
        buf += data
        out = []
        while buf:
            if buf[0] != SYNC:
                i = buf.find(bytes([SYNC]))
                self._skip(i if i >= 0 else len(buf))
                continue
            if len(buf) < 2:
                break
            n = buf[1]
            if n > MAX_PAYLOAD:
                self._skip(1)
                continue
            total = n + 6
            if len(buf) < total:
                break
            body = bytes(buf[1:4 + n])
            crc, = struct.unpack_from("<H", buf, 4 + n)
            if crc != crc16_ccitt(body):
                if self._shadow == 0:
                    self.checksum_errors += 1
                    self._end_run()
                    self._shadow = total
                self._skip(1)
                continue
            self._end_run()
            self._shadow = 0
            out.append(Frame(body[1], body[2], body[3:]))
            del buf[:total]
        if not buf:
            self._end_run()
        return out


@dataclass(frozen=True)
class BoardInfo:
    """HELLO_REPLY: version, DoF, buttons, rate limit, force/stiffness limits, workspace."""

    version: tuple[int, int]
    dof: int
    buttons: int
    max_rate_hz: int
    max_force: float
    max_stiffness: float
    workspace_min: tuple[float, ...]
    workspace_max: tuple[float, ...]
    name: str

    @classmethod
    def parse(cls, p: bytes) -> BoardInfo:
        if len(p) < 14:
            raise ValueError(f"HELLO_REPLY of {len(p)} bytes (need at least 14)")
        major, minor, dof, buttons, rate = struct.unpack_from("<BBBBH", p, 0)
        if not 1 <= dof <= 3:
            raise ValueError(f"DoF {dof} (1 to 3)")
        need = 14 + 8 * dof
        if len(p) < need:
            raise ValueError(f"HELLO_REPLY of {len(p)} bytes for {dof} DoF (need {need})")
        max_force, max_stiffness = struct.unpack_from("<2f", p, 6)
        lo = struct.unpack_from(f"<{dof}f", p, 14)
        hi = struct.unpack_from(f"<{dof}f", p, 14 + 4 * dof)
        name = p[need:].split(b"\0", 1)[0].decode("ascii", "replace")
        return cls((major, minor), dof, buttons, rate, max_force, max_stiffness, lo, hi, name)

    def encode(self) -> bytes:
        return (struct.pack("<BBBBH2f", *self.version, self.dof, self.buttons, self.max_rate_hz,
                            self.max_force, self.max_stiffness)
                + struct.pack(f"<{self.dof}f", *self.workspace_min)
                + struct.pack(f"<{self.dof}f", *self.workspace_max)
                + self.name.encode("ascii")[:32])


def state_payload(t_us: int, position: np.ndarray, velocity: np.ndarray, buttons: int,
                  status: int) -> bytes:
    """STATE: u32 board time (us), f32 position x dof (m), f32 velocity x dof (m/s),
    u16 buttons, u8 status."""
    dof = len(position)
    return (struct.pack("<I", t_us & 0xFFFFFFFF) + struct.pack(f"<{dof}f", *position)
            + struct.pack(f"<{dof}f", *velocity) + struct.pack("<HB", buttons, status))


class DIYHandleDevice(SerialDevice):
    scheme = "diy-handle"
    kind = "handle"
    description = "DIY 1-3 DoF haptic handle, open serial protocol (docs/diy-handle.md)"
    BAUD = 115200
    OPTIONS: ClassVar[tuple[Option, ...]] = (
        Option("rate", int, 0, "STATE frames per second; 0 = the board's default", min=0,
               max=65535),
        Option("timeout", float, 1.0, "seconds to wait for each handshake answer", min=0.01),
        Option("silence", float, 0.5, "seconds without a STATE frame = disconnected",
               min=0.01),
    )
    SPEC = DeviceSpec(max_force=5.0, max_stiffness=1000.0, max_damping=5.0)

    def __init__(self, target: str = "", **kw) -> None:
        super().__init__(target, **kw)
        self.board: BoardInfo | None = None
        self.stale = 0
        self._last_force = np.zeros(3)
        self._tx_lock = threading.Lock()
        self._tx_seq = 0
        self._reset_link()

    def _reset_link(self) -> None:
        self._parser = FrameParser()
        self._backlog: list[Frame] = []
        self._last_seq: int | None = None
        self._last_state = time.monotonic()
        self._t_wraps = 0
        self._last_t_us: int | None = None

    # ------------------------------------------------------------------ sending
    def _send(self, transport: SerialTransport, kind: int, payload: bytes = b"") -> None:
        with self._tx_lock:
            frame = encode_frame(kind, self._tx_seq, payload)
            self._tx_seq = (self._tx_seq + 1) & 0xFF
            transport.write(frame)

    def _await(self, transport: SerialTransport, kinds: tuple[int, ...], what: str) -> Frame:
        deadline = time.monotonic() + self.options["timeout"]
        while time.monotonic() < deadline:
            data = transport.read_available()
            frames = self._count(self._parser.feed(data))
            for i, frame in enumerate(frames):
                if frame.kind == ERROR:
                    text = frame.payload[1:].decode("ascii", "replace")
                    raise HandshakeError(f"{self.url}: the board answered {what} with error "
                                         f"{frame.payload[:1].hex()}: {text}")
                if frame.kind in kinds:
                    self._backlog = frames[i + 1:]  # STATE frames right behind an ACK
                    return frame
        raise HandshakeError(f"{self.url}: no answer to {what} within "
                             f"{self.options['timeout']:g} s (is it a diy-handle board, at "
                             f"{self.options['baud']} baud? see docs/diy-handle.md)")

    def _count(self, frames: list[Frame]) -> list[Frame]:
        p = self._parser
        self.counters.checksum_errors += p.checksum_errors
        self.counters.resyncs += p.resyncs
        p.checksum_errors = p.resyncs = 0
        return frames

    # ------------------------------------------------------------------ hooks
    def _handshake(self, transport: SerialTransport) -> None:
        self._reset_link()
        self._send(transport, STOP)  # a board still streaming from an earlier session
        transport.reset_input()
        self._send(transport, HELLO, bytes(PROTOCOL_VERSION))
        reply = self._await(transport, (HELLO_REPLY,), "HELLO")
        try:
            board = BoardInfo.parse(reply.payload)
        except ValueError as exc:
            raise HandshakeError(f"{self.url}: bad HELLO_REPLY: {exc}") from None
        if board.version[0] != PROTOCOL_VERSION[0]:
            raise HandshakeError(f"{self.url}: the board speaks protocol {board.version[0]}."
                                 f"{board.version[1]}, this driver "
                                 f"{PROTOCOL_VERSION[0]}.{PROTOCOL_VERSION[1]}: update one")
        self.board = board
        self._send(transport, START, struct.pack("<H", self.options["rate"]))
        ack = self._await(transport, (ACK,), "START")
        if len(ack.payload) < 4 or ack.payload[0] != START or ack.payload[1] != 0:
            raise HandshakeError(f"{self.url}: START refused ({ack.payload.hex(' ')})")
        rate, = struct.unpack_from("<H", ack.payload, 2)
        self.info.model = board.name or f"DIY handle ({board.dof} DoF)"
        self.info.firmware = f"protocol {board.version[0]}.{board.version[1]}"
        self.info.rate_hz = float(rate)
        pad = (0.0,) * (3 - board.dof)
        self.info.spec = self.info.spec.updated({
            "max_force": board.max_force, "max_stiffness": board.max_stiffness,
            "workspace_min": tuple(board.workspace_min) + pad,
            "workspace_max": tuple(board.workspace_max) + pad})
        self._last_state = time.monotonic()

    def _new_decoder(self) -> FrameParser:
        return self._parser  # the handshake's parser: it may already hold STATE bytes

    def _read(self) -> list[Sample]:
        out = super()._read()
        if time.monotonic() - self._last_state > self.options["silence"]:
            raise Disconnected(f"no STATE frame for {self.options['silence']:g} s")
        return out

    def _decode(self, data: bytes, t_arrival_ns: int) -> list[Sample]:
        states = []
        frames, self._backlog = self._backlog + self._count(self._parser.feed(data)), []
        for frame in frames:
            if frame.kind != STATE:
                continue
            if self._last_seq is not None:
                gap = (frame.seq - self._last_seq) & 0xFF
                if gap == 0 or gap >= 128:
                    self.stale += 1
                    continue
                self.counters.lost += gap - 1
            self._last_seq = frame.seq
            states.append(frame)
        if not states:
            return []
        self._last_state = time.monotonic()
        dof = self.board.dof if self.board else 1
        need = 4 + 8 * dof + 3
        rows = [f.payload for f in states if len(f.payload) >= need]
        self.counters.frames += len(rows)
        self.counters.resyncs += len(states) - len(rows)
        if not rows:
            return []
        n = len(rows)
        pos, vel = np.zeros((n, 3)), np.zeros((n, 3))
        buttons, status, t_dev = [], [], []
        for i, p in enumerate(rows):
            t_us, = struct.unpack_from("<I", p, 0)
            pos[i, :dof] = struct.unpack_from(f"<{dof}f", p, 4)
            vel[i, :dof] = struct.unpack_from(f"<{dof}f", p, 4 + 4 * dof)
            b, s = struct.unpack_from("<HB", p, 4 + 8 * dof)
            buttons.append(b)
            status.append(s)
            t_dev.append(self._unwrap(t_us))
        valid = np.array([not s & STATUS_FAULT for s in status])
        extras = [{"status": s, "watchdog": bool(s & STATUS_WATCHDOG),
                   "saturated": bool(s & STATUS_SATURATED)} for s in status]
        return list(self.handle_samples(pos, t_arrival_ns, velocity=vel, buttons=buttons,
                                        valid=valid, t_device=t_dev, extras=extras,
                                        force_command=np.tile(self._last_force, (n, 1))))

    def _unwrap(self, t_us: int) -> float:
        if self._last_t_us is not None and t_us < self._last_t_us - (1 << 31):
            self._t_wraps += 1
        self._last_t_us = t_us
        return (t_us + (self._t_wraps << 32)) * 1e-6

    def _send_force(self, force: np.ndarray) -> None:
        dof = self.board.dof if self.board else 3
        self._last_force = np.asarray(force, float).copy()
        try:
            self._send(self.transport, FORCE, struct.pack(f"<{dof}f", *self._last_force[:dof]))
        except Disconnected:
            pass  # the reader thread reports the loss; the board's watchdog zeroes its output
