"""A Haply Inverse3 on a pty, answering the HardwareAPI wire protocol as the device does
(see devices/drivers/inverse3.py): ``0A`` -> ``0B`` + device info, ``2A`` + force ->
``2B`` + position and velocity. It answers requests and streams nothing by itself, except
``BA`` heartbeat notifications every ``heartbeat_s`` seconds (newer firmware does).

The arm is one mass per axis held by the emulated hand (a spring to ``hand``, Haply frame,
m) and pushed by the commanded force (clamped to ``max_force``), stepped at 1 kHz of
emulated time between requests, so a force the driver sends comes back as motion.
Until woken (``0A``) it ignores force requests. Faults: ``garbage`` (random bytes before a
reply); :meth:`hang_up` / :meth:`restart` unplug and replug it (asleep again).
"""

from __future__ import annotations

import struct
import time

import numpy as np

from devices.drivers.inverse3 import (
    DEFAULT_ORIGIN,
    EE_FORCE,
    EE_STATE,
    NOTIFY,
    WAKEUP,
    DeviceInfoReply,
)
from devices.emulators.base import PtyEmulator


class Inverse3Emulator(PtyEmulator):
    name = "inverse3"
    SUPPORTED_FAULTS = ("garbage",)

    def __init__(self, link: str | None = None, *, hand: tuple[float, float, float] | None = None,
                 max_force: float = 10.0, mass: float = 0.15, hand_stiffness: float = 300.0,
                 damping: float = 4.0, heartbeat_s: float = 0.0, device_id: int = 0x3A1,
                 **kw) -> None:
        super().__init__(link, **kw)
        origin = np.array([float(v) for v in DEFAULT_ORIGIN.split(",")])
        self.hand = origin.copy() if hand is None else np.asarray(hand, float)
        self.max_force, self.mass = max_force, mass
        self.hand_stiffness, self.damping = hand_stiffness, damping
        self.heartbeat_s = heartbeat_s
        self.info = DeviceInfoReply(device_id, 3, 2, 7, bytes(range(0x10, 0x20)))
        self.forces: list[tuple[float, float, float]] = []  # every force request, in order
        self.requests: list[int] = []  # request codes, in order
        self.heartbeats = 0
        self.reset_state()

    def reset_state(self) -> None:
        self.streaming = False
        self._buf = bytearray()
        self.awake = False
        self.x = self.hand.copy()
        self.v = np.zeros(3)
        self.force = np.zeros(3)
        self._t: float | None = None
        self._beat = time.monotonic()

    def _advance(self) -> None:
        now = time.monotonic()
        if self._t is None:
            self._t = now
        steps = min(int((now - self._t) / 1e-3), 1000)
        for _ in range(steps):
            a = (self.force - self.hand_stiffness * (self.x - self.hand) - self.damping * self.v)
            self.v = self.v + a / self.mass * 1e-3
            self.x = self.x + self.v * 1e-3
        self._t += steps * 1e-3

    def on_input(self, data: bytes) -> None:
        self._buf += data
        while self._buf:
            code = self._buf[0]
            if code == WAKEUP:
                del self._buf[0]
                self.requests.append(code)
                self.awake = True
                self._reply(self.info.encode())
            elif code == EE_FORCE:
                if len(self._buf) < 13:
                    return
                f = np.array(struct.unpack_from("<3f", self._buf, 1))
                del self._buf[:13]
                self.requests.append(code)
                if not self.awake:
                    continue
                self.forces.append(tuple(f.tolist()))
                norm = float(np.linalg.norm(f))
                self.force = f * (self.max_force / norm) if norm > self.max_force else f
                self._advance()
                self._reply(bytes([EE_STATE]) + struct.pack("<6f", *self.x, *self.v))
            else:
                del self._buf[0]  # unknown byte: the firmware ignores it
        if self.heartbeat_s and time.monotonic() - self._beat >= self.heartbeat_s:
            self._beat = time.monotonic()
            self.heartbeats += 1
            self.send(bytes([NOTIFY, 0x02, 0x02]) + struct.pack("<H", self.heartbeats & 0xFFFF))

    def _reply(self, frame: bytes) -> None:
        f = self.faults
        if f.garbage and self.rng.random() < f.garbage:
            self.injected["garbage"] += 1
            junk = bytes(b for b in self.garbage() if b not in (0x0B, 0x2B, NOTIFY))
            self.send(junk)
        self.injected["good"] += 1
        self.send(frame)
