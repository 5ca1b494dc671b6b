"""The mouse as a force device: a drag on the window becomes ``mouse://`` force samples.

:class:`Poker` turns press / drag / release (rays from the camera) into pokes: the press
picks a body point on the drawn character (stored in the character's frame S_r, so it moves
with the body); while the button is held the force is a spring from that point to the point
under the cursor (on the plane through the picked point facing the camera), ``stiffness``
N/m, at most ``max_force``; the release sends a zero force. Each poke goes into a
:class:`PokeFeed`.

:class:`MouseDevice` (``mouse://FEED``, default feed ``default``) reads a feed like any other
force device: :meth:`devices.base.Device.force_samples` builds the samples, and ``extras``
carry what the router needs (interact/router.py): ``character``, ``point_body`` (S_r, m) and
``frame = "world"`` (the force vector is in the world frame). A session with the window in
another process gives both ends the same queue (:func:`attach_feed` with a
``multiprocessing`` queue); in one process the named feed is shared.
"""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from devices.base import Device, DeviceSpec, Option
from render.picking import pick
from render.scene import Scene
from render.snapshot import Snapshot
from sim import rotations as rot

DEFAULT_STIFFNESS = 600.0  # N/m: a 1 m drag pulls with 600 N (the paper's strong impact)
DEFAULT_MAX_FORCE = 1000.0  # N


@dataclass(frozen=True)
class Poke:
    """One poke sample: when (``t_ns``, the window's perf_counter clock), on whom, where
    (S_r), and the world-frame force (zero on release)."""

    t_ns: int
    character: int
    point_body: tuple[float, float, float]
    force: tuple[float, float, float]


class PokeFeed:
    """Pokes from a window to a mouse device; any queue with ``put`` and ``get_nowait``
    (``queue.SimpleQueue``, ``multiprocessing.Queue``)."""

    def __init__(self, q: Any = None) -> None:
        self.q = q if q is not None else queue.SimpleQueue()

    def put(self, poke: Poke) -> None:
        self.q.put(poke)

    def drain(self) -> list[Poke]:
        out = []
        while True:
            try:
                out.append(self.q.get_nowait())
            except queue.Empty:
                return out


_FEEDS: dict[str, PokeFeed] = {}
_FEEDS_LOCK = threading.Lock()


def feed(name: str = "default") -> PokeFeed:
    """The feed called ``name`` in this process (created on first use)."""
    with _FEEDS_LOCK:
        return _FEEDS.setdefault(name, PokeFeed())


def attach_feed(name: str, f: PokeFeed) -> None:
    """Make ``name`` refer to ``f`` (e.g. a feed over a multiprocessing queue)."""
    with _FEEDS_LOCK:
        _FEEDS[name] = f


class MouseDevice(Device):
    """``mouse://[FEED]``: force samples from pokes on the renderer's window."""

    scheme: ClassVar[str] = "mouse"
    kind: ClassVar[str] = "force"
    description: ClassVar[str] = "forces from mouse drags on the window (render.mouse)"
    OPTIONS: ClassVar[tuple[Option, ...]] = ()
    SPEC: ClassVar[DeviceSpec] = DeviceSpec(max_force=DEFAULT_MAX_FORCE)

    def _connect(self) -> None:
        self._feed = feed(self.target or "default")
        self.info.model = "mouse"
        self.info.port = self.target or "default"

    def _uses_thread(self) -> bool:
        return False  # pokes are queued by the window; poll() drains them

    def _pump(self) -> None:
        pokes = self._feed.drain()
        if not pokes:
            return
        raw = np.zeros((len(pokes), 6))
        raw[:, :3] = [p.force for p in pokes]
        extras = [{"character": p.character, "point_body": list(p.point_body),
                   "frame": "world"} for p in pokes]
        now = self.clock.now_ns()
        samples = self.force_samples(raw, now, t_device=[p.t_ns * 1e-9 for p in pokes],
                                     extras=extras)
        self.queue.put_many(samples)


class Poker:
    """Press / drag / release on the window -> pokes in a feed, and what to draw of them."""

    def __init__(self, f: PokeFeed | None = None, stiffness: float = DEFAULT_STIFFNESS,
                 max_force: float = DEFAULT_MAX_FORCE) -> None:
        self.feed = f if f is not None else feed()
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
        self.feed.put(Poke(t_ns, self.character, tuple(self.point_body.tolist()),
                           (0.0, 0.0, 0.0)))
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
        self.feed.put(Poke(t_ns, self.character, tuple(self.point_body.tolist()),
                           tuple(f.tolist())))
