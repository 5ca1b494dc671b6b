"""Pacing the fixed-step loop on ``time.perf_counter_ns``, and measuring how well it keeps time.

Tick k is due at ``t0 + k * period``. :meth:`Pacer.wait` sleeps until ``spin`` before the
due time, then spins on the clock (``time.sleep`` alone wakes 50–1000 µs late). The loop
keeps the GIL through the spin and the GIL switch interval (0.5 ms) is longer than the spin
and a tick's work: a device reader thread (a Bota frame costs it ~130 µs of Python) cannot
force a hand-off just before a tick; it decodes while the loop sleeps, or in the middle of a
tick, which costs latency, not lateness. The process
asks for a timer slack of 1 ns and, where allowed, SCHED_FIFO (:func:`realtime_setup`).

Overrun policy: a tick that starts late is run at once, and so are the ticks that fell due
meanwhile (catch-up, back to back, no sleeping), up to ``max_catchup`` of them; if the loop
is further behind than that, the excess ticks are dropped: the schedule jumps forward, the
simulation skips that time (it runs slower than the wall clock), and the drop is counted and
reported as an ``overrun`` event. Lateness (start − due) is measured for every tick that
runs, catch-up ticks included.

Python's cyclic garbage collector does not run inside a tick: the loop runs it in its
slack, before the pacer sleeps (:class:`Collector`).
"""

from __future__ import annotations

import ctypes
import gc
import os
import sys
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

PR_SET_TIMERSLACK = 29
DEFAULT_SPIN_US = 200.0
DEFAULT_MAX_CATCHUP = 10
SWITCH_INTERVAL_S = 5e-4
IDLE_SLACK_NS = 300_000  # slack before the spin that a collection needs (one takes ~0.05 ms)
OVERDUE = 16  # a collection this many thresholds late runs even without the slack
RING = 1 << 17  # ticks of lateness/period kept for percentiles (131 s at 1 kHz)


class Realtime:
    """Tune this process for the loop while in the ``with`` block, then put things back.

    Timer slack 1 ns (sleeps end on time), a GIL switch interval of 0.5 ms (see the module
    docstring), ``gc.freeze()`` (what exists is never scanned again) and, if
    ``fifo`` and allowed (root, CAP_SYS_NICE or an rtprio limit), SCHED_FIFO for the calling
    thread. Enter it *before* opening devices: their reader threads inherit the policy, so a
    reader holding the GIL is not preempted by other programs while the loop waits for it.
    """

    def __init__(self, fifo: bool = True, priority: int = 10) -> None:
        self.fifo = fifo
        self.priority = priority
        self.got = "normal"
        self._old_policy: tuple[int, os.sched_param] | None = None
        self._old_switch = sys.getswitchinterval()

    def __enter__(self) -> Realtime:
        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0)
        except (OSError, AttributeError):
            pass
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        gc.freeze()
        if self.fifo and hasattr(os, "sched_setscheduler"):
            try:
                old = (os.sched_getscheduler(0), os.sched_getparam(0))
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
                self._old_policy = old
                self.got = f"SCHED_FIFO {self.priority}"
            except OSError:
                pass
        return self

    def __exit__(self, *exc: object) -> None:
        if self._old_policy is not None:
            try:
                os.sched_setscheduler(0, *self._old_policy)
            except OSError:
                pass
            self._old_policy = None
        sys.setswitchinterval(self._old_switch)
        gc.unfreeze()


class Collector:
    """Python's cyclic garbage collector, run by the loop in its slack (:meth:`Pacer.wait`,
    before it sleeps) instead of wherever an allocation trips it, in the middle of a tick.

    Left to itself the collector stopped ticks for 0.6–1.2 ms twice a second (its middle
    generation) and for 0.1 s once a minute (the oldest, scanning the recording's chunk
    index and everything else the session keeps). In the ``with`` block: what exists is
    collected once and frozen (never scanned again), automatic collection is off, and
    :meth:`collect` runs a young collection when its threshold is reached, then freezes what
    survived it: every collection scans only what the ticks allocated since the last one
    (~0.05 ms), the cycles among it are freed, and what lives on is the session's state.
    (A cycle that dies after surviving a collection waits for the end of the session.)
    """

    def __init__(self) -> None:
        self.collections = 0  # young collections in the block
        self._was_enabled = True

    def __enter__(self) -> Collector:
        self._was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._was_enabled:
            gc.enable()

    def collect(self, slack_ns: int) -> None:
        """A young collection when the allocations since the last reach the collector's
        threshold and ``slack_ns`` (time left before the pacer's spin) leaves room for it,
        or when it is long overdue (a loop that never has the slack still frees its cycles)."""
        count, limit = gc.get_count()[0], gc.get_threshold()[0]
        if count < limit or (slack_ns < IDLE_SLACK_NS and count < OVERDUE * limit):
            return
        gc.collect(0)
        gc.freeze()
        self.collections += 1


@dataclass
class TickTime:
    start_ns: int  # when the tick began (perf_counter_ns)
    lateness_ns: int  # start - due
    dropped: int  # ticks dropped just before this one (overrun)


class LoopStats:
    """Lateness and period of every tick, and the work of every tick with the bare
    ``mj_step`` inside it (rings for percentiles, exact counters)."""

    def __init__(self, period_ns: int, ring: int = RING) -> None:
        self.period_ns = period_ns
        self._ring = ring
        # written per tick as Python arrays (a store costs a third of numpy's), read as numpy
        self._rings = [array("q", bytes(8 * ring)) for _ in range(4)]
        self._late, self._period, self._work, self._step = self._rings
        self.lateness, self.period, self.work, self.step = (np.frombuffer(a, np.int64)
                                                            for a in self._rings)
        # work: ns the tick spent outside the pacer's wait; step: the world's mj_step in it
        self.worked = 0
        self.ticks = 0
        self.overruns_1ms = 0  # ticks that started more than 1 ms late
        self.dropped = 0  # ticks skipped by the overrun policy
        self.overrun_events = 0
        self.max_lateness_ns = 0
        self.max_period_ns = 0
        self._last_start: int | None = None
        self._rate_mark: tuple[int, int] | None = None  # (ticks, ns) at the last rate reading
        self.rate_hz = 0.0
        self.rate_window_s = 1.0  # what the last rate reading spanned (1 s before any)

    def record(self, tick: TickTime) -> None:
        k = self.ticks % self._ring
        late = tick.lateness_ns
        self._late[k] = late
        if self._last_start is not None:
            p = tick.start_ns - self._last_start
            self._period[k] = p
            if p > self.max_period_ns:
                self.max_period_ns = p
        else:
            self._period[k] = -1
        self._last_start = tick.start_ns
        self.ticks += 1
        if late > 1_000_000:
            self.overruns_1ms += 1
        if tick.dropped:
            self.dropped += tick.dropped
            self.overrun_events += 1
        if late > self.max_lateness_ns:
            self.max_lateness_ns = late

    def record_work(self, work_ns: int, step_ns: int) -> None:
        """One tick's work (its start to its end) and the mj_step inside it."""
        k = self.worked % self._ring
        self._work[k] = work_ns
        self._step[k] = step_ns
        self.worked += 1

    def work_summary(self) -> dict[str, dict[str, float]]:
        """``tick_work_us`` and ``mujoco_step_us`` percentiles over the ticks kept."""
        n = min(self.worked, len(self.work))
        return {"tick_work_us": _percentiles(self.work[:n] / 1e3),
                "mujoco_step_us": _percentiles(self.step[:n] / 1e3)}

    def update_rate(self, now_ns: int) -> float:
        """The frequency counter: ticks per second since the previous call (which was
        :attr:`rate_window_s` ago)."""
        if self._rate_mark is not None:
            self.rate_window_s = (now_ns - self._rate_mark[1]) / 1e9
            if now_ns > self._rate_mark[1]:
                self.rate_hz = (self.ticks - self._rate_mark[0]) * 1e9 / (now_ns
                                                                         - self._rate_mark[1])
        self._rate_mark = (self.ticks, now_ns)
        return self.rate_hz

    def summary(self, last: int | None = None) -> dict:
        """Percentiles in µs over the ticks kept (``last``: only the newest that many, what
        the once-a-second status needs: a second's sort, not the whole ring's, on the loop's
        thread), plus the exact counters."""
        n = min(self.ticks, len(self.lateness))
        if last is not None and last < n:
            idx = np.arange(self.ticks - last, self.ticks) % len(self.lateness)
            late, per = self.lateness[idx] / 1e3, self.period[idx]
        else:
            late, per = self.lateness[:n] / 1e3, self.period[:n]
        per = per[per >= 0] / 1e3

        def pct(a: np.ndarray, q: float) -> float:
            return round(float(np.percentile(a, q)), 1) if len(a) else 0.0

        return {
            "ticks": self.ticks,
            "rate_hz": round(self.rate_hz, 1),
            "period_us": {"p50": pct(per, 50), "p99": pct(per, 99),
                          "max": round(self.max_period_ns / 1e3, 1)},
            "lateness_us": {"p50": pct(late, 50), "p99": pct(late, 99),
                            "max": round(self.max_lateness_ns / 1e3, 1)},
            "overruns": self.overruns_1ms,
            "dropped": self.dropped,
            "overrun_events": self.overrun_events,
        }


def _percentiles(a: np.ndarray) -> dict[str, float]:
    if not len(a):
        return {"p50": 0.0, "p99": 0.0, "max": 0.0}
    p50, p99 = np.percentile(a, (50, 99))
    return {"p50": round(float(p50), 1), "p99": round(float(p99), 1),
            "max": round(float(a.max()), 1)}


class Pacer:
    """Fixed-period ticks on ``perf_counter_ns``: sleep, then spin; bounded catch-up."""

    def __init__(self, period_ns: int, *, spin_us: float = DEFAULT_SPIN_US,
                 max_catchup: int = DEFAULT_MAX_CATCHUP) -> None:
        if period_ns <= 0:
            raise ValueError("period must be > 0")
        self.period_ns = int(period_ns)
        self.spin_ns = int(spin_us * 1e3)
        self.max_catchup = int(max_catchup)
        self.next_ns = 0

    def start(self, now_ns: int | None = None) -> int:
        self.next_ns = time.perf_counter_ns() if now_ns is None else now_ns
        return self.next_ns

    def wait(self, idle: Callable[[int], None] | None = None) -> TickTime:
        """Block until the next tick is due; apply the overrun policy; schedule the next.
        ``idle`` (the loop's deferred work, :meth:`Collector.collect`) is called first with
        the time left before the spin."""
        clock = time.perf_counter_ns
        due = self.next_ns
        now = clock()
        if idle is not None:
            idle(due - now - self.spin_ns)
            now = clock()
        if due - now > self.spin_ns:
            time.sleep((due - now - self.spin_ns) * 1e-9)
            now = clock()
        while now < due:
            now = clock()
        behind = (now - due) // self.period_ns  # ticks (after this one) already due
        dropped = 0
        if behind > self.max_catchup:
            dropped = int(behind - self.max_catchup)
            due += dropped * self.period_ns
        self.next_ns = due + self.period_ns
        return TickTime(start_ns=now, lateness_ns=now - due, dropped=dropped)
