"""Watching files an editor saves: which of them changed since the last look.

The live window reloads the keyframe set and the session config when they are saved
(render.live_keyframes, interact.live_config). A look compares each file's modification time
and size with the last look's (a file that is missing counts as a state of its own), at most
every ``poll_s``, so it costs a few ``stat`` calls a second.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

POLL_S = 0.25  # s between looks at the files


class FileWatch:
    """The files ``files()`` names (asked anew at every look: what is watched may change)."""

    def __init__(self, files: Callable[[], Sequence[Path]], poll_s: float = POLL_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.files = files
        self.poll_s = poll_s
        self.clock = clock
        self._next = clock() + poll_s
        self._stamp = self._stamps()

    def _stamps(self) -> tuple:
        out = []
        for f in self.files():
            try:
                st = f.stat()
                out.append((str(f), st.st_mtime_ns, st.st_size))
            except OSError:
                out.append((str(f), None, None))
        return tuple(out)

    def changed(self) -> bool:
        """True once after a watched file changed (looking at most every ``poll_s``)."""
        now = self.clock()
        if now < self._next:
            return False
        self._next = now + self.poll_s
        stamp = self._stamps()
        if stamp == self._stamp:
            return False
        self._stamp = stamp
        return True

    def rearm(self) -> None:
        """Take the files as they are now as seen (after a reload named other files)."""
        self._stamp = self._stamps()
