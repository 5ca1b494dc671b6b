"""Poking with the mouse: press / drag / release on the window become pokes.

:class:`Poker` turns rays from the camera into pokes: the press picks a body point on the
drawn character (stored in the character's frame S_r, so it moves with the body); while the
button is held the force is a spring from that point to the point under the cursor (on the
plane through the picked point facing the camera), ``stiffness`` N/m, at most ``max_force``;
the release sends a zero force. Each poke goes to a :data:`PokeSink`, in a session the
``send`` of a ``mouse://`` device's feed (devices/drivers/mouse.py), so a poke is a force
sample like any other and records and replays.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from common import rotations as rot
from render.picking import pick
from render.scene import Scene
from render.snapshot import Snapshot

DEFAULT_STIFFNESS = 600.0  # N/m: a 1 m drag pulls with 600 N (the paper's strong impact)
DEFAULT_MAX_FORCE = 1000.0  # N

PokeSink = Callable[[int, int, tuple[float, float, float], tuple[float, float, float]], None]
"""Receives (t_ns on the window's perf_counter clock, character id, point in S_r, force)."""


def _drop(t_ns: int, character: int, point_body: tuple[float, float, float],
          force: tuple[float, float, float]) -> None:
    """The sink of a window that nobody routes pokes from."""


class Poker:
    """Press / drag / release on the window -> pokes to a sink, and what to draw of them."""

    def __init__(self, sink: PokeSink = _drop, stiffness: float = DEFAULT_STIFFNESS,
                 max_force: float = DEFAULT_MAX_FORCE) -> None:
        self.sink = sink
        self.stiffness = stiffness
        self.max_force = max_force
        self.index: int | None = None  # the poked character's row in the snapshots
        self.character = 0  # and its id (what the router is told)
        self.point_body = np.zeros(3)
        self._plane_n = np.zeros(3)
        self._plane_p = np.zeros(3)
        self.target = np.zeros(3)
        self.force = np.zeros(3)
        self.point_world = np.zeros(3)

    @property
    def active(self) -> bool:
        return self.index is not None

    def press(self, scene: Scene, snap: Snapshot, origin: np.ndarray, direction: np.ndarray,
              view_dir: np.ndarray, t_ns: int) -> bool:
        """Pick under the ray; True if a character was hit (the poke starts, force zero)."""
        hit = pick(scene, origin, direction)
        if hit is None:
            return False
        k = hit.character
        body = rot.to_matrix(np.asarray(snap.quat[k], float))
        self.index = k
        self.character = int(snap.char_ids()[k])
        self.point_body = body.T @ (hit.point - np.asarray(snap.r[k], float))
        self._plane_n = -np.asarray(view_dir, float) / np.linalg.norm(view_dir)
        self._plane_p = hit.point.copy()
        self.target = hit.point.copy()
        self.point_world = hit.point.copy()
        self.force = np.zeros(3)
        self._send(snap, t_ns)
        return True

    def drag(self, origin: np.ndarray, direction: np.ndarray) -> None:
        """Move the spring's far end to where the ray meets the drag plane."""
        if not self.active:
            return
        denom = float(np.dot(direction, self._plane_n))
        if abs(denom) < 1e-9:
            return
        t = float(np.dot(self._plane_p - origin, self._plane_n)) / denom
        if t > 0:
            self.target = np.asarray(origin, float) + t * np.asarray(direction, float)

    def update(self, snap: Snapshot, t_ns: int) -> None:
        """Recompute the force from the body point's current place and send it (each frame
        while the button is held, so the router's hold never runs out)."""
        if self.active:
            self._send(snap, t_ns)

    def release(self, t_ns: int) -> None:
        """Let go: a zero force on the same point, then no poke."""
        if not self.active:
            return
        self.force = np.zeros(3)
        self.sink(t_ns, self.character, tuple(self.point_body.tolist()), (0.0, 0.0, 0.0))
        self.index = None

    def visual(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(point, force) to draw while poking (Snapshot.poke)."""
        return (self.point_world, self.force) if self.active else None

    def _send(self, snap: Snapshot, t_ns: int) -> None:
        k = int(self.index)
        if k >= snap.n:  # the world was reset to fewer characters
            self.index = None
            return
        body = rot.to_matrix(np.asarray(snap.quat[k], float))
        self.point_world = np.asarray(snap.r[k], float) + body @ self.point_body
        f = self.stiffness * (self.target - self.point_world)
        mag = float(np.linalg.norm(f))
        if mag > self.max_force:
            f *= self.max_force / mag
        self.force = f
        self.sink(t_ns, self.character, tuple(self.point_body.tolist()), tuple(f.tolist()))
