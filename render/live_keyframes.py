"""The animator's loop in the live window (paper §5.3): edit the keyframe set, save, look.

:class:`LiveKeyframes` is the window's pose source. It watches the set's file (and the
skeleton it names); when either is saved it reloads and validates the set within
``common.watch.POLL_S``: a good set replaces the pose at once (the walked distance and the
behaviour fades carry over, so nothing jumps but the poses) and the HUD says "keyframes
reloaded"; a broken one leaves the last good set in place and the HUD shows the one-line
error until the file is fixed. The set before the last reload is kept, and
:meth:`toggle_ghost` draws its pose beside each character ("ghost"), doing the same motion,
to compare before and after.
When the session replays its last push (interact.last_push), :meth:`follow` takes the poses
back to where they were when that push began, so the replayed reaction is posed as the first
one was, with the set of now.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from common.errors import UserError
from common.watch import FileWatch
from render.snapshot import KeyframePoser, Snapshot
from sim.display import DisplayedPose

SHOW_S = 4.0  # s the "reloaded" note stays on the HUD
GHOST_GAP = 1.8  # m beside each character, across the view


class LiveKeyframes:
    """The current and the previous keyframe set of a live view, reloaded on save."""

    def __init__(self, path: str | None = None, clock: Callable[[], float] = time.monotonic
                 ) -> None:
        from sim.keyframes import resolve_set

        self.clock = clock
        self.path = resolve_set(path)
        self.poser: KeyframePoser | None = None
        self.previous: KeyframePoser | None = None
        self.ghost = False
        self.error = ""
        self.reloads = 0
        self._pushes = self._replays = 0  # the session's counts, as last seen
        self._at_push: KeyframePoser | None = None  # the poses' state when the push began
        self._note_until = -math.inf
        self._load()
        self._watch = FileWatch(self._files, clock=clock)

    def _files(self) -> list[Path]:
        files = [self.path]
        if self.poser is not None:
            files.append(Path(self.poser.skeleton.source))
        return files

    def _load(self) -> bool:
        try:
            poser = KeyframePoser(str(self.path))
        except (UserError, OSError) as exc:  # ConfigError is a UserError: one line
            self.error = str(exc).splitlines()[0]
            return False
        if self.poser is not None:
            poser.continue_from(self.poser)
            self.previous = self.poser
        self.poser = poser
        self.error = ""
        return True

    def poll(self) -> None:
        """Reload if a watched file changed since the last look (at most every POLL_S)."""
        if not self._watch.changed():
            return
        had = self.poser is not None
        if self._load():
            self.reloads += 1
            self._note_until = self.clock() + SHOW_S if had else -math.inf
            self._watch.rearm()  # the skeleton the set names now

    def follow(self, pushes: int, replays: int, replaying: bool) -> None:
        """Before posing a snapshot: keep the pose state of the moment the last push began
        (``pushes`` went up), and go back to it when that push is replayed (``replays`` went
        up); both sets, the current and the ghost's, continue from it."""
        pushed, replayed = pushes != self._pushes, replays != self._replays
        self._pushes, self._replays = pushes, replays
        if pushed and (replaying or not replayed):  # the push came first (or alone)
            self._at_push = self.poser.fork() if self.poser is not None else None
        if replayed and self._at_push is not None:
            for poser in (self.poser, self.previous):
                if poser is not None:
                    poser.continue_from(self._at_push)
        if pushed and replayed and not replaying:  # a push after the replay ended it
            self._at_push = self.poser.fork() if self.poser is not None else None

    def toggle_ghost(self) -> None:
        self.ghost = not self.ghost

    def hud(self) -> list[str]:
        """HUD lines: the reload note or the error, and the ghost's legend."""
        lines = []
        if self.error:
            lines.append(f"keyframes NOT reloaded, keeping the last good set: {self.error}")
        elif self.clock() < self._note_until:
            lines.append(f"keyframes reloaded: {self.path.name}")
        if self.ghost:
            lines.append("ghost: the keyframes before the last reload" if self.previous
                         else "ghost: no earlier keyframes yet (save the set to make one)")
        return lines

    def pose(self, snap: Snapshot, right: np.ndarray) -> Snapshot:
        """``snap`` posed by the current set; with the ghost on, the previous set's pose of
        each character beside it (``GHOST_GAP`` along ``right``, the screen's x), as extra
        characters numbered after the live ones (so a poke on a ghost goes nowhere)."""
        pose = self.poser(snap) if self.poser is not None else None
        ghost = self.previous(snap) if self.previous is not None else None
        snap.pose = pose
        snap.status = snap.status + self.hud()
        if not self.ghost or ghost is None or pose is None:
            return snap
        n = snap.n
        both = Snapshot(t=snap.t, r=np.concatenate([snap.r, snap.r + GHOST_GAP * right]),
                        quat=np.concatenate([snap.quat, snap.quat]),
                        ids=np.concatenate([snap.char_ids(), n + np.arange(n)]),
                        pose=DisplayedPose.join([pose, ghost.moved(GHOST_GAP * right)]),
                        state=None if snap.state is None else snap.state * 2,
                        behavior=None if snap.behavior is None else snap.behavior * 2,
                        force=snap.force, point=snap.point, objects=snap.objects,
                        proxy=snap.proxy, proxy_radius=snap.proxy_radius, poke=snap.poke,
                        status=snap.status)
        if snap.force is not None:
            both.force = np.concatenate([snap.force, np.zeros_like(snap.force)])
            both.point = np.concatenate([snap.point, snap.point])
        return both
