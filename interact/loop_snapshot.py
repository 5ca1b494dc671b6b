"""The loop's state in shared memory: how the loop process shows the renderer what is going on.

The loop writes; any number of readers (the window, a video writer, a benchmark) read
without ever blocking it. A sequence counter (seqlock) makes reads consistent: the writer
makes it odd, writes, makes it even; a reader copies and retries if it saw it odd or changed.
The loop writes a snapshot only when a reader has asked for one since the last (a counter
in the header the readers bump; :meth:`SnapshotBuffer.read` with ``fresh_s`` asks and waits
for it): a window drawing 60 frames a second costs the loop 60 snapshots, not one every few
ticks, a session nobody watches none, and what is drawn is at most a tick old.

What a :class:`LoopSnapshot` holds (world frame, SI): for each of N characters ``r``, ``rdot``,
``theta``, ``theta_dot``, ``quat`` (w, x, y, z, world-from-S_r), ``state`` and ``behavior``
(indices into sim.state.STATE_NAMES / BEHAVIOR_NAMES), the external ``force`` acting on it
and its application ``point``; for each of D devices whether it is ``connected``, its sample
rate (Hz, over the last second), its route's current world ``route_force``/``route_point``
and character, whether a command switched it off (``device_off``: the window's impacts
key), and for handles and pose inputs their proxy (``proxy_state`` NO_PROXY / RELEASED /
COUPLED, world ``proxy`` position and ``proxy_radius``) and the ``feedback`` force last
commanded (N, the handle's mount target frame); and the loop's ``tick``, ``sim_time``,
``loop_rate_hz``, lateness p99 (µs), overrun count, ``paused``; the last push
(interact.last_push): ``pushes`` begun, ``replays`` started, whether the world shows a
replay of the last push (``replaying``, until the next push begins) and the simulated time
``push_t`` the last push began. ``status`` is a short JSON text (device names and
counters), updated about once a second. What the physics overlay draws (sim.contacts: each
character's ``cop``, ``floor_fn``, ``foot``, ``contact_points``, ``contact_forces``) is
published only with some snapshots (the window's frame rate is enough) and stays between.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from multiprocessing import shared_memory
from typing import Any

import numpy as np

from sim.contacts import CONTACT_SLOTS, Contacts

_STATUS_BYTES = 8192
# name -> (dtype, shape given (N, D))
_FIELDS: tuple[tuple[str, str, Any], ...] = (
    ("r", "f8", lambda n, d: (n, 3)),
    ("rdot", "f8", lambda n, d: (n, 3)),
    ("theta", "f8", lambda n, d: (n, 3)),
    ("theta_dot", "f8", lambda n, d: (n, 3)),
    ("quat", "f8", lambda n, d: (n, 4)),
    ("force", "f8", lambda n, d: (n, 3)),
    ("point", "f8", lambda n, d: (n, 3)),
    ("state", "i8", lambda n, d: (n,)),
    ("behavior", "i8", lambda n, d: (n,)),
    ("connected", "i8", lambda n, d: (d,)),
    ("device_rate_hz", "f8", lambda n, d: (d,)),
    ("route_force", "f8", lambda n, d: (d, 3)),
    ("route_point", "f8", lambda n, d: (d, 3)),
    ("route_character", "i8", lambda n, d: (d,)),
    ("route_active", "i8", lambda n, d: (d,)),
    ("device_off", "i8", lambda n, d: (d,)),
    ("proxy_state", "i8", lambda n, d: (d,)),
    ("proxy", "f8", lambda n, d: (d, 3)),
    ("proxy_radius", "f8", lambda n, d: (d,)),
    ("feedback", "f8", lambda n, d: (d, 3)),
    ("cop", "f8", lambda n, d: (n, 2)),
    ("floor_fn", "f8", lambda n, d: (n,)),
    ("foot", "f8", lambda n, d: (n, 2)),
    ("contact_points", "f8", lambda n, d: (n, CONTACT_SLOTS, 3)),
    ("contact_forces", "f8", lambda n, d: (n, CONTACT_SLOTS, 3)),
)
# proxy_state of a device: no proxy (a force device), released, coupled
NO_PROXY, RELEASED, COUPLED = 0, 1, 2
# header: seq, tick, n, d, paused, overruns, status_len, running, pushes, replays, replaying,
# wanted (the readers' requests), commands (sent by the parent); then f8: sim_time, rate,
# p99, push_t, the rate asked for
_HEAD_I, _HEAD_F = 13, 5
_WANTED, _COMMANDS = 11, 12


@dataclass
class LoopSnapshot:
    tick: int
    sim_time: float
    loop_rate_hz: float
    lateness_p99_us: float
    overruns: int
    paused: bool
    running: bool
    r: np.ndarray
    rdot: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    quat: np.ndarray
    force: np.ndarray
    point: np.ndarray
    state: np.ndarray
    behavior: np.ndarray
    connected: np.ndarray
    device_rate_hz: np.ndarray
    route_force: np.ndarray
    route_point: np.ndarray
    route_character: np.ndarray
    route_active: np.ndarray
    device_off: np.ndarray
    proxy_state: np.ndarray
    proxy: np.ndarray
    proxy_radius: np.ndarray
    feedback: np.ndarray
    cop: np.ndarray
    floor_fn: np.ndarray
    foot: np.ndarray
    contact_points: np.ndarray
    contact_forces: np.ndarray
    status: dict[str, Any]
    pushes: int = 0
    replays: int = 0
    replaying: bool = False
    push_t: float = 0.0
    target_rate_hz: float = 0.0  # the rate asked for (the HUD shows it beside the achieved)

    @property
    def contacts(self) -> Contacts:
        return Contacts(self.contact_points, self.contact_forces, self.cop, self.floor_fn,
                        self.foot)


def _layout(n: int, d: int) -> tuple[dict[str, tuple[int, str, tuple[int, ...]]], int]:
    off = 8 * (_HEAD_I + _HEAD_F)
    out = {}
    for name, dtype, shape_of in _FIELDS:
        shape = shape_of(n, d)
        out[name] = (off, dtype, shape)
        off += 8 * int(np.prod(shape))
    return out, off + _STATUS_BYTES


class SnapshotBuffer:
    """One shared-memory block; ``create=True`` in the owner, else attach by ``name``."""

    def __init__(self, n_characters: int, n_devices: int, name: str | None = None,
                 create: bool = True) -> None:
        self.n, self.d = n_characters, n_devices
        layout, size = _layout(n_characters, n_devices)
        self.shm = shared_memory.SharedMemory(name=name, create=create, size=size)
        self.owner = create  # only the owner unlinks (our spawned child shares its tracker)
        buf = self.shm.buf
        self._hi = np.ndarray((_HEAD_I,), np.int64, buf, 0)
        self._hf = np.ndarray((_HEAD_F,), np.float64, buf, 8 * _HEAD_I)
        self._a = {k: np.ndarray(shape, dt, buf, off) for k, (off, dt, shape) in layout.items()}
        self._status = np.ndarray((_STATUS_BYTES,), np.uint8, buf, size - _STATUS_BYTES)
        # the header as the loop reads its counters every tick (Python ints, not numpy's)
        self._counters = buf[:8 * _HEAD_I].cast("q")
        self._served = 0  # the request count the last snapshot answered
        if create:
            self._hi[:] = 0
            self._hi[2], self._hi[3] = n_characters, n_devices
            self._a["quat"][:, 0] = 1.0

    @property
    def name(self) -> str:
        return self.shm.name

    # -- writer -------------------------------------------------------------------------
    def wanted(self) -> bool:
        """Whether a reader asked for a snapshot since the last one was written."""
        return self._counters[_WANTED] != self._served

    def commands_sent(self) -> int:
        """How many commands the parent has put on the session's queue so far
        (:meth:`command_sent`): the loop looks at the queue only when it is behind that."""
        return self._counters[_COMMANDS]

    def command_sent(self) -> None:
        """Count one command put on the session's queue (the parent, after the put)."""
        self._hi[_COMMANDS] += 1

    def publish(self, *, tick: int, sim_time: float, state: Any, force: np.ndarray,
                point: np.ndarray, connected: np.ndarray, device_rate_hz: np.ndarray,
                route_force: np.ndarray, route_point: np.ndarray,
                route_character: np.ndarray, route_active: np.ndarray,
                loop_rate_hz: float, lateness_p99_us: float, overruns: int, paused: bool,
                running: bool = True, status: dict[str, Any] | None = None,
                devices: dict[str, np.ndarray] | None = None,
                push: tuple[int, int, bool, float] = (0, 0, False, 0.0),
                target_rate_hz: float = 0.0, contacts: Contacts | None = None) -> None:
        """``devices``: the optional per-device fields (``device_off``, ``proxy_state``,
        ``proxy``, ``proxy_radius``, ``feedback``); what is not given stays as it was, and
        so do the ``contacts`` (``World.contacts()``) when not given.
        ``push``: (pushes, replays, replaying, push_t) of the last push."""
        hi, a = self._hi, self._a
        self._served = self._counters[_WANTED]  # a request from now on asks for the next one
        hi[0] += 1  # odd: writing
        hi[1], hi[4], hi[5], hi[7] = tick, int(paused), overruns, int(running)
        hi[8], hi[9], hi[10] = push[0], push[1], int(push[2])
        hf = self._hf
        hf[0], hf[1], hf[2], hf[3], hf[4] = (sim_time, loop_rate_hz, lateness_p99_us, push[3],
                                             target_rate_hz)
        a["r"][:] = state.r
        a["rdot"][:] = state.rdot
        a["theta"][:] = state.theta
        a["theta_dot"][:] = state.theta_dot
        a["quat"][:] = state.quat
        a["state"][:] = state.state
        a["behavior"][:] = state.behavior
        a["force"][:] = force
        a["point"][:] = point
        a["connected"][:] = connected
        a["device_rate_hz"][:] = device_rate_hz
        a["route_force"][:] = route_force
        a["route_point"][:] = route_point
        a["route_character"][:] = route_character
        a["route_active"][:] = route_active
        for k, v in (devices or {}).items():
            a[k][:] = v
        if contacts is not None:
            a["cop"][:], a["floor_fn"][:], a["foot"][:] = contacts.cop, contacts.normal, \
                contacts.foot
            a["contact_points"][:], a["contact_forces"][:] = contacts.point, contacts.force
        if status is not None:
            raw = json.dumps(status, separators=(",", ":")).encode()[:_STATUS_BYTES]
            self._status[: len(raw)] = np.frombuffer(raw, np.uint8)
            hi[6] = len(raw)
        hi[0] += 1  # even: consistent

    def mark_stopped(self) -> None:
        self._hi[0] += 1
        self._hi[7] = 0
        self._hi[0] += 1

    # -- reader -------------------------------------------------------------------------
    def read(self, retries: int = 1000, fresh_s: float = 0.0) -> LoopSnapshot | None:
        """A consistent copy, or None if the writer has published nothing yet.
        ``fresh_s`` > 0: ask the loop for a snapshot and wait up to that long for one written
        after the asking (else the last there is: the loop is behind, paused in a debugger
        or gone)."""
        hi = self._hi
        if fresh_s > 0:
            seq = int(hi[0])
            newer = seq + (2 if seq % 2 == 0 else 3)  # one begun after the request, done
            hi[_WANTED] += 1
            deadline = time.perf_counter() + fresh_s
            while hi[0] < newer and time.perf_counter() < deadline:
                time.sleep(1e-4)
        for _ in range(retries):
            seq = int(hi[0])
            if seq == 0:
                return None
            if seq & 1:
                continue
            head = hi.copy()
            hf = self._hf.copy()
            arrays = {k: v.copy() for k, v in self._a.items()}
            status_len = int(head[6])
            raw = bytes(self._status[:status_len]) if status_len else b""
            if int(hi[0]) == seq:
                try:
                    status = json.loads(raw) if raw else {}
                except ValueError:
                    status = {}
                return LoopSnapshot(tick=int(head[1]), sim_time=float(hf[0]),
                                loop_rate_hz=float(hf[1]), lateness_p99_us=float(hf[2]),
                                overruns=int(head[5]), paused=bool(head[4]),
                                running=bool(head[7]), status=status, pushes=int(head[8]),
                                replays=int(head[9]), replaying=bool(head[10]),
                                push_t=float(hf[3]), target_rate_hz=float(hf[4]), **arrays)
        return None

    def close(self) -> None:
        self._counters.release()
        self._a.clear()
        self._hi = self._hf = self._status = None  # type: ignore[assignment]
        self.shm.close()
        if self.owner:
            try:
                self.shm.unlink()
            except FileNotFoundError:
                pass
