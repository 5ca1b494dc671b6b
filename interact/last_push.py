"""Replaying the last push (paper §5.3's loop): change the keyframes or the gains, then look
at the same reaction again, as often as one likes.

A *push* begins on the tick the routed forces go from nothing to something, and ends on the
tick they are nothing again (or after ``MAX_PUSH_S``). When it begins, :class:`LastPush` saves
the world's state (:meth:`sim.world.World.save_state`: MuJoCo's, the controller's and its
state machine's, the AI's) before the world steps; while it lasts, it keeps each tick's
wrench as the world was handed it (force, point and couple of each character pushed). The
``replay`` command restores the saved state and hands the world the same wrenches, tick by
tick, then nothing: the same push from the same moment, so the same reaction on the
simulated clock, bit for bit (with the controller and AI settings of now, so an edited
config shows its effect; :meth:`sim.world.World.reconfigure`).

While it replays, the live forces (mouse, sensors, impacts) do not act; a live push that
*begins* then ends the replay and becomes the last push. ``replay`` is a session command,
recorded and replayed at its tick like the others, so a replayed session replays its pushes
too. Handles act through their proxies' contacts, not through routed forces: they are not
part of a push.
"""

from __future__ import annotations

import numpy as np

from interact.router import Applied
from sim.world import World, WorldState

MAX_PUSH_S = 10.0  # s of wrenches kept: a sensor that never reads zero is not one long push


class _Tape:
    """The wrenches of a push, one per tick: what the router applied (its flat array: each
    character's force, point, couple and whether it was pushed), in blocks of preallocated
    rows. A tick appends one row copy (no object per tick for the collector to scan), and a
    new push lets go of a few blocks, not of ten seconds of small arrays (a stall of
    milliseconds in the tick)."""

    BLOCK = 1000  # ticks per block

    def __init__(self, n: int, n_routes: int) -> None:
        self.n = n
        self.n_routes = n_routes
        self._blocks: list[np.ndarray] = []  # (B, applied_size)
        self._len = 0

    def __len__(self) -> int:
        return self._len

    def append(self, a: Applied) -> None:
        j, k = divmod(self._len, self.BLOCK)
        if k == 0 and j == len(self._blocks):
            self._blocks.append(np.empty((self.BLOCK, len(a.buf))))
        self._blocks[j][k] = a.buf
        self._len += 1

    def __getitem__(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Tick ``i`` of the push: the characters pushed and their force, point and couple."""
        j, k = divmod(i, self.BLOCK)
        a = Applied(self._blocks[j][k], self.n_routes, 0.0, False)
        ids = np.flatnonzero(a.pushed)
        w = a.wrench[:, ids]
        return ids, w[0], w[1], w[2]


class LastPush:
    """The last push of a session and its replays; :meth:`step` runs every tick the world
    steps, :meth:`replay` on the command."""

    def __init__(self, n_characters: int, n_routes: int, dt: float) -> None:
        self.n = n_characters
        self.n_routes = n_routes
        self.dt = dt
        self.max_ticks = max(1, round(MAX_PUSH_S / dt))
        self.saved: WorldState | None = None
        self.t0 = 0.0  # simulated time the push began
        self.wrenches = _Tape(n_characters, n_routes)
        self.pushes = 0  # pushes begun
        self.replays = 0  # replays started
        self.replaying = False  # the world shows a replay (until the next push begins)
        self._capturing = False
        self._next: int | None = None  # the wrench due while replaying, else None
        self._live = False  # live forces acted in the last step

    def step(self, world: World, applied: Applied | None) -> Applied | None:
        """Before the world steps, after the router handed it the live forces (``applied``;
        None: nothing acts, nor did): note a push beginning, keep its wrench, or hand the
        world the replayed wrench instead. Returns what acts."""
        live = applied is not None and applied.acts
        began = live and not self._live
        self._live = live
        if began:  # a new push, also during a replay (which it ends)
            self._next = None
            self.replaying = False
            self.saved = world.save_state()
            self.t0 = world.time
            self.wrenches = _Tape(self.n, self.n_routes)
            self._capturing = True
            self.pushes += 1
        if self._capturing:
            if live and len(self.wrenches) < self.max_ticks:
                self.wrenches.append(applied)
            else:
                self._capturing = False
        if self._next is None:
            return applied
        if self._next == len(self.wrenches):  # the push is over: the world goes on live
            self._next = None
            if not live:
                world.clear_external_forces()
            return applied
        ids, force, point, torque = self.wrenches[self._next]
        self._next += 1
        world.clear_external_forces()
        world.set_external_force(ids, force, point)
        world.set_external_torque(ids, torque)
        return self._applied(ids, force, point, torque)

    def replay(self, world: World) -> bool:
        """Put ``world`` back to just before the last push began and replay it from the
        next step; False (nothing done) when no push has begun yet."""
        if self.saved is None:
            return False
        world.restore_state(self.saved)
        self._capturing = False  # a push still going on is kept as far as it went
        self._next = 0
        self.replaying = True
        self.replays += 1
        return True

    def _applied(self, ids: np.ndarray, f: np.ndarray, p: np.ndarray,
                 tq: np.ndarray) -> Applied:
        """What a replayed tick applies, as the router reports it: no route acts."""
        r, n = self.n_routes, self.n
        force, point, torque = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        force[ids], point[ids], torque[ids] = f, p, tq
        return Applied.of(route_force=np.zeros((r, 3)), route_point=np.zeros((r, 3)),
                          route_active=np.zeros(r, bool), route_character=np.zeros(r, np.int64),
                          force=force, point=point, torque=torque, dt=self.dt)
