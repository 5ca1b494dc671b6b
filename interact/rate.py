"""What this machine can hold: the tick's cost, and the rate ``--rate auto`` picks from it
(the highest of 1000, 500 and 250 Hz that it holds). ``interact run --rate auto`` measures it
before the session starts (:func:`measure_tick_cost`); at a fixed rate the live session
measures its own first second of ticks (:func:`cost_of`) and says in one line when the rate
is not held.

The probe is the session's own tick (world, router, loop bookkeeping; no devices, no file)
run on a simulated clock as fast as possible on the session's config and characters, so it
costs what the live ticks will cost on this machine now, load included. A rate holds when
the tick's p99 work leaves :data:`HEADROOM` of its period free (for the devices' reader
threads, the recording's flushes and the machine's other programs).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.config import SimConfig

RATES = (1000.0, 500.0, 250.0)  # Hz, what --rate auto chooses from, best first
HEADROOM = 0.6  # the tick's p99 work may take this share of the period
PROBE_TICKS = 200
WARMUP_TICKS = 30  # the first ticks pay for imports and caches: not counted


@dataclass(frozen=True)
class TickCost:
    """The probe's per-tick work (µs), with the bare mj_step of the same ticks."""

    p50_us: float
    p99_us: float
    mj_step_us: float

    def holds(self, rate_hz: float) -> bool:
        return self.p99_us <= HEADROOM * 1e6 / rate_hz

    def as_dict(self) -> dict[str, float]:
        return {"p50_us": self.p50_us, "p99_us": self.p99_us, "mj_step_us": self.mj_step_us}


def measure_tick_cost(cfg: SimConfig, n_characters: int, ticks: int = PROBE_TICKS,
                      on_tick: Callable[[Any], None] | None = None) -> TickCost:
    """Run the probe (``on_tick``: the session hook, which the tests use to inflate it)."""
    from interact.session import Session
    from interact.session_config import SessionOptions

    opts = SessionOptions(sim=cfg, n_characters=n_characters, clock="sim", speed=None,
                          max_ticks=ticks + WARMUP_TICKS, source="tick cost probe")
    session = Session(opts, on_tick=on_tick)
    session.run()
    return cost_of(session.stats, WARMUP_TICKS)


def cost_of(stats: Any, skip: int = 0) -> TickCost:
    """The work of the ticks ``stats`` (interact.loop.LoopStats) kept, after ``skip``."""
    n = min(stats.worked, len(stats.work))
    work = stats.work[skip:n] / 1e3
    step = stats.step[skip:n] / 1e3
    if not len(work):
        return TickCost(0.0, 0.0, 0.0)
    p50, p99 = np.percentile(work, (50, 99))
    return TickCost(round(float(p50), 1), round(float(p99), 1),
                    round(float(np.median(step)), 1))


def auto_rate(cost: TickCost) -> float:
    """The highest of :data:`RATES` that ``cost`` holds (the lowest if none does)."""
    return next((r for r in RATES if cost.holds(r)), RATES[-1])


def advice(cost: TickCost, rate_hz: float) -> str | None:
    """One line when ``rate_hz`` cannot be held here, else None."""
    if cost.holds(rate_hz):
        return None
    best = auto_rate(cost)
    offer = (f"--rate auto would pick {best:.0f} Hz" if cost.holds(best) else
             "even 250 Hz is more than it holds")
    return (f"this machine cannot hold {rate_hz:.0f} Hz: a tick costs {cost.p99_us:.0f} us "
            f"(p99) of the {1e6 / rate_hz:.0f} us period; {offer} (the highest of "
            f"{'/'.join(f'{r:.0f}' for r in RATES)} Hz it holds)")
