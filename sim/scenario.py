"""Running a world on the simulated clock: sampling its state and summarising what happened.

Used by ``interact simulate``, the demo and the tests, so that they all see the same run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sim.state import FALLING, STATE_NAMES, CharacterState, tilt_angle
from sim.world import World


@dataclass
class RunSummary:
    """Per-character facts of a run, for the printed summary."""

    start: np.ndarray  # (N, 3) start positions
    falls: np.ndarray  # (N,) how many times each entered `falling`
    peak_tilt: np.ndarray  # (N,) largest tilt from the vertical (rad)
    final: CharacterState | None = None
    # each character's controller states in the order entered (a state again when re-entered)
    states_seen: list[list[str]] = field(default_factory=list)

    def lines(self) -> list[str]:
        s = self.final
        assert s is not None
        out = []
        for i in range(s.n):
            d = s.r[i] - self.start[i]
            out.append(
                f"character {i}: {STATE_NAMES[s.state[i]]}, fell {int(self.falls[i])}x, "
                f"moved {np.hypot(d[0], d[2]):.2f} m (dx {d[0] + 0.0:+.2f}, dz {d[2] + 0.0:+.2f}), "
                f"turned {np.degrees(s.theta[i, 1]) + 0.0:+.1f} deg, "
                f"peak tilt {np.degrees(self.peak_tilt[i]):.1f} deg"
            )
        return out


def run(
    world: World,
    duration: float,
    sample_every: int = 10,
    on_sample: Callable[[World, CharacterState], None] | None = None,
) -> RunSummary:
    """Step ``world`` for ``duration`` simulated seconds; call ``on_sample`` every
    ``sample_every`` steps (and once at the start)."""
    start = world.state()
    summary = RunSummary(start=start.r.copy(), falls=np.zeros(world.n, dtype=np.int64),
                         peak_tilt=np.zeros(world.n))
    seen = [[STATE_NAMES[k]] for k in start.state]
    if on_sample:
        on_sample(world, start)
    prev = start.state.copy()
    steps = int(round(duration / world.dt))
    for k in range(1, steps + 1):
        world.step()
        ctrl_state = world.controller.state if world.controller is not None else prev
        entered = (ctrl_state == FALLING) & (prev != FALLING)
        summary.falls += entered
        if (ctrl_state != prev).any():
            for i in np.flatnonzero(ctrl_state != prev):
                seen[i].append(STATE_NAMES[ctrl_state[i]])
            prev = ctrl_state.copy()
        if k % sample_every == 0 or k == steps:
            s = world.state()
            tilt = tilt_angle(s.rot)
            summary.peak_tilt = np.maximum(summary.peak_tilt, tilt)
            if on_sample:
                on_sample(world, s)
    summary.final = world.state()
    summary.states_seen = seen
    return summary
