"""Motion patterns (paper §6: "approximately 30 totally different patterns of motions").

A pattern is what a trial looks like after the push, in words an animator would use:

- the sequence of controller states it goes through (upright, falling, fallen, standing
  up), each with the keyframe animation that dominates the pose blend during it (the one
  whose pose is furthest from the neutral stance, most of the time; ``still`` when no
  animation moves the pose by more than ``STILL_DEG``), runs shorter than ``MIN_RUN_S``
  being flicker and dropped;
- plus the direction of its largest lean (the fall direction when it falls), one of eight
  sectors around the character's own heading at that moment, or ``no lean`` under
  ``LEAN_DEG``.

The dominant animation of each frame is computed while the trial runs
(:class:`AnimationLabeler`, vectorised over characters); patterns are counted over all
trials and one representative of each goes on a contact sheet.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from common import rotations as rot
from sim.interpolation import PoseSpace
from sim.state import STATE_NAMES

STILL_DEG = 3.0  # mean joint rotation from the stance under which no animation shows
MIN_RUN_S = 0.2  # s: shorter runs of one label are flicker
LEAN_DEG = 5.0
SECTORS = ("forward", "forward-left", "left", "back-left", "back", "back-right", "right",
           "forward-right")
STILL = -1


class AnimationLabeler:
    """Which animation of the set dominates the pose blend at points q of Q.

    For each dimension of Q, the pose with only that coordinate moved from the hub is
    compared with the hub pose (mean joint angle); the dimension that moves the pose most
    wins, and of the animations running along it (same behaviour, the coordinate within
    the keys' range) the one whose line lies nearest in the other coordinates is named.
    """

    def __init__(self, space: PoseSpace) -> None:
        self.space = space
        kset = space.kset
        self.kset = kset
        self.names = [a.name for a in kset.animations]
        self._hub_pose = [space.pose(kset.hub[None], b)[0] for b in range(len(kset.behaviors))]

    def __call__(self, q: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(N,) animation indices (``STILL`` = none shows) for q (N, D), behaviours b (N,)."""
        kset, hub = self.kset, self.kset.hub
        n, dims = len(q), len(kset.dims)
        moved = np.zeros((n, dims))
        for bi in np.unique(b):
            m = np.flatnonzero(b == bi)
            for a in range(dims):
                qa = np.tile(hub, (len(m), 1))
                qa[:, a] = q[m, a]
                pose = self.space.pose_in(qa, int(bi))
                moved[m, a] = rot.angle_between(pose, self._hub_pose[bi][None]).mean(axis=1)
        along = np.argmax(moved, axis=1)
        out = np.full(n, STILL, dtype=np.int64)
        for i in np.flatnonzero(moved[np.arange(n), along] >= math.radians(STILL_DEG)):
            out[i] = self._nearest(q[i], int(b[i]), int(along[i]))
        return out

    def _nearest(self, q: np.ndarray, b: int, a: int) -> int:
        kset, dims = self.kset, self.kset.dims
        best, best_d = STILL, math.inf
        for k, anim in enumerate(kset.animations):
            if anim.b != b or anim.along != a:
                continue
            if not _within(dims[a], [key.coords[a] for key in anim.keys], kset.hub[a], q[a]):
                continue
            d = sum(float(dims[v].distance(q[v], anim.anchor[v]) / dims[v].span) ** 2
                    for v in range(len(dims)) if v != a)
            if d < best_d:
                best, best_d = k, d
        return best


def _within(dim, keys: list[float], hub: float, x: float) -> bool:
    """Whether ``x`` lies on the stretch of ``dim`` an animation's keys cover from the hub.
    On a periodic dimension a cycle (no gap over half the period) covers everything; other
    animations cover the arc between the hub and their keys (a fall to the right does not
    reach around to the left)."""
    if dim.periodic:
        c = np.sort(np.mod(np.asarray(keys) - dim.lo, dim.span))
        gaps = np.diff(np.concatenate([c, [c[0] + dim.span]]))
        if gaps.max() <= dim.span / 2:
            return True
        half = dim.span / 2
        rel = [(k - hub + half) % dim.span - half for k in keys]
        x = (x - hub + half) % dim.span - half
        keys = rel + [0.0]
    else:
        keys = list(keys) + [hub]
    return min(keys) - 1e-9 <= x <= max(keys) + 1e-9


@dataclass(frozen=True)
class Pattern:
    steps: tuple[tuple[str, str], ...]  # (state, dominant animation) after the push
    lean: str  # sector of the largest lean, or "no lean"

    @property
    def label(self) -> str:
        return " > ".join(f"{s}: {a}" for s, a in self.steps) + f"; lean {self.lean}"


def pattern_of(t: np.ndarray, state: np.ndarray, animation: np.ndarray, theta: np.ndarray,
               push_time: float, fps: float, names: Sequence[str]) -> Pattern:
    """The pattern of one trial from its per-frame controller state, dominant animation
    (index into ``names`` or STILL) and θ, counting from the push."""
    after = t >= push_time - 0.5 / fps
    state, animation, theta = state[after], animation[after], theta[after]
    min_run = max(1, int(round(MIN_RUN_S * fps)))
    steps: list[tuple[str, str]] = []
    for s, start, stop in _runs(state, min_run):
        labels = animation[start:stop]
        moving = labels[labels != STILL]
        counts = Counter(moving.tolist())
        top = counts.most_common(1)
        anim = names[top[0][0]] if top and top[0][1] >= min_run else "still"
        step = (STATE_NAMES[s], anim)
        if not steps or steps[-1] != step:
            steps.append(step)
    tilt = np.hypot(theta[:, 0], theta[:, 2])
    k = int(np.argmax(tilt)) if len(tilt) else 0
    if not len(tilt) or tilt[k] < math.radians(LEAN_DEG):
        lean = "no lean"
    else:  # θx leans left, θz forward
        sector = int(round(math.atan2(theta[k, 0], theta[k, 2]) / (math.pi / 4))) % 8
        lean = SECTORS[sector]
    return Pattern(tuple(steps), lean)


def _runs(values: np.ndarray, min_run: int) -> list[tuple[int, int, int]]:
    """(value, start, stop) runs of equal values; runs shorter than ``min_run`` are merged
    into the run before them (the first into the one after)."""
    runs: list[list[int]] = []
    for i, v in enumerate(values.tolist()):
        if runs and runs[-1][0] == v:
            runs[-1][2] = i + 1
        else:
            runs.append([v, i, i + 1])
    kept: list[list[int]] = []
    for run in runs:
        if run[2] - run[1] < min_run and kept:
            kept[-1][2] = run[2]
        elif kept and kept[-1][0] == run[0]:
            kept[-1][2] = run[2]
        else:
            kept.append(run)
    if len(kept) > 1 and kept[0][2] - kept[0][1] < min_run:
        kept[1][1] = kept[0][1]
        kept.pop(0)
    return [tuple(r) for r in kept]


@dataclass
class PatternGroup:
    pattern: Pattern
    members: list[int]  # indices of the trials showing it
    representative: int  # the trial shown on the contact sheet


def group_patterns(patterns: Sequence[Pattern], conditions: Sequence[int]) -> list[PatternGroup]:
    """Distinct patterns, most frequent first; each represented by the first trial of the
    condition that shows it most often."""
    members: dict[Pattern, list[int]] = {}
    for i, p in enumerate(patterns):
        members.setdefault(p, []).append(i)
    groups = []
    for p, idx in members.items():
        common = Counter(conditions[i] for i in idx).most_common(1)[0][0]
        groups.append(PatternGroup(p, idx, next(i for i in idx if conditions[i] == common)))
    return sorted(groups, key=lambda g: (-len(g.members), g.pattern.label))
