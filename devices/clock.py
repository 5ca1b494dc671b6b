"""Clocks that timestamp samples: the wall clock of the real-time loop, or a simulated one.

Both count integer nanoseconds. The wall clock is ``time.perf_counter_ns`` (what the 1 kHz
loop paces itself with), so arrival stamps compare directly with loop times. A
:class:`SimClock` only moves when the caller advances it, which makes mock devices
deterministic: advance, then poll.
"""

from __future__ import annotations

import time


class WallClock:
    """``time.perf_counter_ns``; devices on it read in their own thread."""

    simulated = False

    def now_ns(self) -> int:
        return time.perf_counter_ns()


class SimClock:
    """A clock that only the caller moves; devices on it generate samples when polled."""

    simulated = True

    def __init__(self, t_ns: int = 0) -> None:
        self._t_ns = int(t_ns)

    def now_ns(self) -> int:
        return self._t_ns

    @property
    def time(self) -> float:
        """Current time in seconds."""
        return self._t_ns * 1e-9

    def advance(self, seconds: float) -> int:
        """Move forward by ``seconds`` (rounded to whole ns); returns the new time in ns."""
        if seconds < 0:
            raise ValueError("a simulated clock cannot go backwards")
        self._t_ns += round(seconds * 1e9)
        return self._t_ns

    def set_ns(self, t_ns: int) -> None:
        if t_ns < self._t_ns:
            raise ValueError("a simulated clock cannot go backwards")
        self._t_ns = int(t_ns)


Clock = WallClock | SimClock
WALL_CLOCK = WallClock()
