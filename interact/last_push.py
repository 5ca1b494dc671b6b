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

from dataclasses import dataclass

import numpy as np

from interact.router import Applied
from sim.world import World, WorldState

MAX_PUSH_S = 10.0  # s of wrenches kept: a sensor that never reads zero is not one long push


@dataclass(frozen=True)
class _Wrench:
    """One tick of a push: the characters pushed and their force, point and couple."""

    ids: np.ndarray
    force: np.ndarray
    point: np.ndarray
    torque: np.ndarray

    @classmethod
    def of(cls, a: Applied) -> _Wrench:
        ids = np.flatnonzero(a.force.any(axis=1) | a.torque.any(axis=1))
        return cls(ids, a.force[ids].copy(), a.point[ids].copy(), a.torque[ids].copy())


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
        self.wrenches: list[_Wrench] = []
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
        live = applied is not None and bool(applied.force.any() or applied.torque.any())
        began = live and not self._live
        self._live = live
        if began:  # a new push, also during a replay (which it ends)
            self._next = None
            self.replaying = False
            self.saved = world.save_state()
            self.t0 = world.time
            self.wrenches = []
            self._capturing = True
            self.pushes += 1
        if self._capturing:
            if live and len(self.wrenches) < self.max_ticks:
                self.wrenches.append(_Wrench.of(applied))
            else:
                self._capturing = False
        if self._next is None:
            return applied
        if self._next == len(self.wrenches):  # the push is over: the world goes on live
            self._next = None
            if not live:
                world.clear_external_forces()
            return applied
        w = self.wrenches[self._next]
        self._next += 1
        world.clear_external_forces()
        world.set_external_force(w.ids, w.force, w.point)
        world.set_external_torque(w.ids, w.torque)
        return self._applied(w)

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

    def _applied(self, w: _Wrench) -> Applied:
        """What a replayed tick applies, as the router reports it: no route acts."""
        r, n = self.n_routes, self.n
        force, point, torque = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        force[w.ids], point[w.ids], torque[w.ids] = w.force, w.point, w.torque
        return Applied(route_force=np.zeros((r, 3)), route_point=np.zeros((r, 3)),
                       route_active=np.zeros(r, bool), route_character=np.zeros(r, np.int64),
                       force=force, point=point, torque=torque, dt=self.dt)
