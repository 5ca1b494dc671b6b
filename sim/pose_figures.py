"""How well the displayed character meets the floor: the figures ``interact pose --positions``
prints and the tests hold (issue 11), measured on the very points the renderer draws.

- **penetration**: the deepest any point (joints, heels, toe tips, hand tips) goes below the
  floor, over every frame;
- **float**: while the rigid body is upright or standing up, the highest the lowest point of
  the feet rises above the floor (the heels and toe tips, and the skin around the ankle and
  toe joints: a foot lying on its instep touches too);
- **slide**: over each stance phase (consecutive frames in which a foot is planted; for poses
  without plant flags, those in which its lowest contact is within ``STANCE_HEIGHT`` of the
  floor or below it), how far a point of the sole (heel, toe tip) moves along the floor while it
  touches it (within ``STANCE_HEIGHT``), from where it first touched: a foot rolling from the
  heel onto its toes does not slide. The 95th percentile and the largest over all phases;
- **planted share while walking**: of the frames in which the rigid body is upright and moving
  faster than ``WALKING``, the share of (frame, foot) pairs planted;
- **joint step**: the largest turn of any joint between consecutive frames, outside the
  ``IMPACT_WINDOW`` after the start of each push.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common import rotations as rot
from sim.skeleton import Skeleton

STANCE_HEIGHT = 0.01  # m: without plant flags, a foot this close to the floor stands
WALKING = 0.15  # m/s
IMPACT_WINDOW = 0.1  # s
IMPACT_FORCE = 20.0  # N


@dataclass
class PoseFigures:
    """One character's figures (metres, degrees)."""

    penetration: float
    float_height: float
    slide_p95: float
    slide_max: float
    stance_phases: int
    planted_walking: float  # nan when it never walked
    joint_step: float

    def line(self) -> str:
        walk = ("" if np.isnan(self.planted_walking)
                else f", planted {100 * self.planted_walking:.0f}% of walking")
        return (f"below floor {100 * self.penetration:.1f} cm, float {100 * self.float_height:.1f}"
                f" cm, foot slide p95 {100 * self.slide_p95:.1f} cm (max "
                f"{100 * self.slide_max:.1f} cm over {self.stance_phases} stance phases){walk}, "
                f"largest joint step {self.joint_step:.0f} deg")


def pose_figures(skel: Skeleton, t: np.ndarray, points: np.ndarray, local: np.ndarray,
                 planted: np.ndarray | None, state: np.ndarray, speed: np.ndarray,
                 force: np.ndarray) -> list[PoseFigures]:
    """Figures per character of frames at times ``t`` (T,): ``points`` (T, N, P, 3) in the
    skeleton's point table order, ``local`` (T, N, J, 4) joint rotations, ``planted``
    (T, N, L) per limb (None: judge stance by height), ``state`` (T, N) controller state
    names, ``speed`` (T, N) horizontal speed of the rigid body, ``force`` (T, N) magnitude of
    the force acting on it."""
    feet = [k for k, lb in enumerate(skel.limbs) if lb.kind == "foot"]
    contacts = [list(skel.limbs[k].contacts) for k in feet]
    clearance = skel.clearance()
    skin = [c + [skel.limbs[k].end] + list(np.flatnonzero(skel.parents == skel.limbs[k].end))
            for k, c in zip(feet, contacts, strict=True)]
    onset = (force > IMPACT_FORCE) & ~np.vstack([np.zeros((1, force.shape[1]), bool),
                                                 force[:-1] > IMPACT_FORCE])
    out = []
    for i in range(points.shape[1]):
        y = points[:, i, :, 1]
        upright = np.isin(state[:, i], ["upright", "standing_up"])
        lowest = np.min([(y[:, c] - clearance[c]).min(axis=1) for c in skin], axis=0)
        walking = (state[:, i] == "upright") & (speed[:, i] > WALKING)
        slides, shares = [], []
        for f, c in zip(feet, contacts, strict=True):
            stance = (planted[:, i, f] if planted is not None
                      else y[:, c].min(axis=1) < STANCE_HEIGHT)
            shares.append(stance[walking])
            slides += _slides(points[:, i, c], stance)
        share = np.concatenate(shares)
        turn = np.degrees(rot.angle_between(local[1:, i], local[:-1, i])).max(axis=1)
        after = np.zeros(len(t) - 1, dtype=bool)
        for k in np.flatnonzero(onset[:, i]):
            after |= (t[1:] > t[k] - 1e-9) & (t[1:] <= t[k] + IMPACT_WINDOW + 1e-9)
        s = np.array(slides) if slides else np.zeros(1)
        out.append(PoseFigures(
            penetration=float(max(0.0, -y.min())),
            float_height=float(max(0.0, lowest[upright].max())) if upright.any() else 0.0,
            slide_p95=float(np.percentile(s, 95)), slide_max=float(s.max()),
            stance_phases=len(slides),
            planted_walking=float(share.mean()) if share.size else float("nan"),
            joint_step=float(turn[~after].max()) if (~after).any() else 0.0))
    return out


def _slides(sole: np.ndarray, stance: np.ndarray) -> list[float]:
    """Per stance phase (of two frames or more), the farthest any sole point (T, C, 3) moves
    along the floor from where it first touched it in the phase, while it touches it."""
    out = []
    edges = np.diff(np.concatenate([[0], stance.astype(int), [0]]))
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if b - a < 2:
            continue
        worst = 0.0
        for c in range(sole.shape[1]):
            p = sole[a:b, c]
            down = np.flatnonzero(p[:, 1] < STANCE_HEIGHT)
            if down.size:
                d = np.linalg.norm((p[down] - p[down[0]])[:, [0, 2]], axis=1)
                worst = max(worst, float(d.max()))
        out.append(worst)
    return out
