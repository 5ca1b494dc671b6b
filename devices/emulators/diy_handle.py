"""A DIY handle board on a pty, speaking the protocol of docs/diy-handle.md exactly as the
Arduino sketch in devices/firmware/diy_handle/ does: HELLO -> HELLO_REPLY, START -> ACK and
STATE frames at the requested rate, STOP -> ACK, FORCE frames rendered (clamped to the
board's max force), the 100 ms force watchdog, and its own sequence numbers.

The handle is a mass on each axis held by the emulated user's hand (a spring to a moving
hand position plus damping) and pushed by the commanded force, so a force the driver sends
comes back as motion. ``hand`` sets the hand's trajectory: ``still`` or ``sine`` (amplitude
``amplitude`` m at ``freq`` Hz on the first axis).

Faults: those of :class:`Faults` (garbage, bad_checksum, truncate, status = the board's
fault bit, nan), plus :meth:`stale_frame` (the last STATE frame again, same sequence
number) and :attr:`frozen` (the board hangs: no more frames, but it still reads what the
host sends, so a zero FORCE after the hang reaches it and is logged).
"""

from __future__ import annotations

import math
import struct
import time

import numpy as np

from devices.drivers.diy_handle import (
    ACK,
    FORCE,
    HELLO,
    HELLO_REPLY,
    PROTOCOL_VERSION,
    START,
    STATE,
    STATUS_FAULT,
    STATUS_SATURATED,
    STATUS_WATCHDOG,
    STOP,
    BoardInfo,
    FrameParser,
    encode_frame,
    state_payload,
)
from devices.emulators.base import PtyEmulator

WATCHDOG_S = 0.1


class DIYHandleEmulator(PtyEmulator):
    name = "diy-handle"
    SUPPORTED_FAULTS = ("garbage", "bad_checksum", "truncate", "status", "nan")

    def __init__(self, link: str | None = None, *, dof: int = 1, max_force: float = 4.0,
                 max_stiffness: float = 800.0, workspace: float = 0.06, max_rate: int = 1000,
                 hand: str = "still", amplitude: float = 0.02, freq: float = 0.5,
                 mass: float = 0.05, hand_stiffness: float = 200.0, damping: float = 2.0,
                 buttons: int = 0, version: tuple[int, int] = PROTOCOL_VERSION,
                 name: str = "diy-handle emulator", **kw) -> None:
        kw.setdefault("rate_hz", 500.0)
        super().__init__(link, **kw)
        if not 1 <= dof <= 3:
            raise ValueError(f"dof={dof}: 1 to 3")
        if hand not in ("still", "sine"):
            raise ValueError(f"hand={hand!r}: still or sine")
        self.board = BoardInfo(tuple(version), dof, 4, max_rate, max_force, max_stiffness,
                               (-workspace,) * dof, (workspace,) * dof, name)
        self.default_rate = self.rate_hz
        self.hand, self.amplitude, self.freq = hand, amplitude, freq
        self.mass, self.hand_stiffness, self.damping = mass, hand_stiffness, damping
        self.buttons = buttons
        self.frozen = False
        self.forces: list[tuple[int, tuple[float, ...]]] = []  # (perf_counter_ns, force)
        self.host_frames: list[int] = []  # types received, in order
        self.stale_forces = 0
        self.sent: list[bytes] = []  # every STATE payload, faulty ones included
        self.reset_state()

    def reset_state(self) -> None:
        self.streaming = False
        self._parser = FrameParser()
        self._seq = 0
        self._host_seq: int | None = None
        self._last = b""
        self.force = np.zeros(self.board.dof)
        self._force_at = time.monotonic()
        self.x = np.zeros(self.board.dof)
        self.v = np.zeros(self.board.dof)
        self._t_sim: float | None = None
        self._t0 = time.monotonic()

    # --- host -> board -----------------------------------------------------------------
    def _frame(self, kind: int, payload: bytes = b"") -> bytes:
        frame = encode_frame(kind, self._seq, payload)
        self._seq = (self._seq + 1) & 0xFF
        return frame

    def on_input(self, data: bytes) -> None:
        for f in self._parser.feed(data):
            self.host_frames.append(f.kind)
            if self._host_seq is not None:
                gap = (f.seq - self._host_seq) & 0xFF
                if gap == 0 or gap >= 128:
                    self.stale_forces += f.kind == FORCE
                    continue
            self._host_seq = f.seq
            if f.kind == HELLO:
                self.send(self._frame(HELLO_REPLY, self.board.encode()))
            elif f.kind == START:
                rate, = struct.unpack_from("<H", f.payload.ljust(2, b"\0"))
                rate = min(rate or int(self.default_rate), self.board.max_rate_hz)
                self.rate_hz = float(rate)
                self.send(self._frame(ACK, struct.pack("<BBH", START, 0, rate)))
                self._t_sim = None
                self._force_at = time.monotonic()
                self.streaming = True
            elif f.kind == STOP:
                self.streaming = False
                self.force[:] = 0.0
                self.send(self._frame(ACK, struct.pack("<BBH", STOP, 0, 0)))
            elif f.kind == FORCE and len(f.payload) >= 4 * self.board.dof:
                force = np.array(struct.unpack_from(f"<{self.board.dof}f", f.payload))
                self.forces.append((time.perf_counter_ns(), tuple(force.tolist())))
                if not np.all(np.isfinite(force)):
                    force = np.zeros(self.board.dof)
                self.force = force
                self._force_at = time.monotonic()

    # --- board -> host -----------------------------------------------------------------
    def next_pieces(self) -> list[bytes]:
        return [] if self.frozen else super().next_pieces()

    def hand_position(self, t: float) -> np.ndarray:
        p = np.zeros(self.board.dof)
        if self.hand == "sine":
            p[0] = self.amplitude * math.sin(2 * math.pi * self.freq * t)
        return p

    def _step(self) -> tuple[float, int]:
        """Advance the simulated handle to now; returns (time, status bits)."""
        now = time.monotonic()
        status = 0
        force = self.force
        if now - self._force_at > WATCHDOG_S:
            force = np.zeros(self.board.dof)
            status |= STATUS_WATCHDOG
        norm = float(np.linalg.norm(force))
        if norm > self.board.max_force:
            force = force * (self.board.max_force / norm)
            status |= STATUS_SATURATED
        t = now - self._t0
        dt = 0.0 if self._t_sim is None else min(now - self._t_sim, 0.02)
        self._t_sim = now
        steps = max(1, math.ceil(dt / 0.0005))
        h = dt / steps
        target = self.hand_position(t)
        for _ in range(steps):
            a = (force + self.hand_stiffness * (target - self.x) - self.damping * self.v) \
                / self.mass
            self.v = self.v + h * a
            self.x = self.x + h * self.v
        return t, status

    def _state(self, status_extra: int = 0, nan: bool = False) -> bytes:
        t, status = self._step()
        pos = self.x.copy()
        if nan:
            pos[0] = float("nan")
        payload = state_payload(int(t * 1e6), pos, self.v, self.buttons,
                                status | status_extra)
        self._last = self._frame(STATE, payload)
        self.sent.append(payload)
        return self._last

    def encode(self, i: int, t: float) -> bytes:
        return self._state()

    def encode_fault(self, kind: str, i: int, t: float) -> bytes:
        if kind == "bad_checksum":
            frame = bytearray(self._state())
            frame[-1] ^= 0xFF
            return bytes(frame)
        if kind == "truncate":
            return self._state()[:-3]
        if kind == "status":
            return self._state(STATUS_FAULT)
        if kind == "nan":
            return self._state(nan=True)
        raise ValueError(kind)

    def stale_frame(self) -> bytes:
        """The last STATE frame again, with its (now stale) sequence number."""
        return self._last
