"""The mouse as a force device: pokes on the window become ``mouse://`` force samples.

The window's :class:`render.mouse.Poker` turns press / drag / release into pokes (a body
point in the character's frame S_r and a world-frame force) and sends each one to a
:class:`PokeFeed`. :class:`MouseDevice` (``mouse://FEED``, default feed ``default``) reads a
feed like any other force device: :meth:`devices.base.Device.force_samples` builds the
samples, and ``extras`` carry what the router needs (interact/router.py): ``character``,
``point_body`` (S_r, m) and ``frame = "world"`` (the force vector is in the world frame). A
session with the window in another process gives both ends the same queue
(:func:`attach_feed` with a ``multiprocessing`` queue); in one process the named feed is
shared.
"""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from devices.base import Device, DeviceSpec, Option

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

    def send(self, t_ns: int, character: int, point_body: tuple[float, float, float],
             force: tuple[float, float, float]) -> None:
        """One poke, as the window's Poker sends it (a :data:`render.mouse.PokeSink`)."""
        self.q.put(Poke(t_ns, character, point_body, force))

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
    description: ClassVar[str] = "forces from mouse drags on the window"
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
