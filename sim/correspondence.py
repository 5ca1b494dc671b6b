"""From the rigid-body state to a pose: the correspondence function (paper §5.2) and B cross-fades.

:class:`Correspondence` maps R = {r, θ, ṙ, θ̇} of N characters into Q: Θ = θ (identity), and the
walk/sidestep phases from the distance travelled along the heading frame's axes,

    D_front = ∫ e_zc · ṙ_xz dt,   D_side = ∫ e_xc · ṙ_xz dt        (eqs. 6, 7)
    (D_x, D_z) = (p(D_side / stride_side), p(D_front / stride_front)),   p(x) = x - ⌊x⌋   (8, 9)

integrated over time with the trapezoidal rule (state per character). The stride lengths (metres
per cycle) are the set's ``[correspondence]``; a :class:`PhaseMap` may replace eq. 8's p(·) and
the stride by ones calibrated from the keyframes' own foot travel (:mod:`sim.display` does), and
``shift`` moves a character's cycles without it travelling (settling to a standing phase).
Dimensions a set adds beyond the paper's are held at their defaults unless the caller (the AI)
sets them with :meth:`Correspondence.set`.

:class:`Animator` adds the behaviour dimension: the values of B are adjacent (§5.2), so when the
AI changes B the pose cross-fades from the old behaviour's subspace to the new one over the
set's ``blend_time`` instead of snapping, and a change in the middle of a fade continues from
where the fade is (the weights move at a bounded rate, so the pose is continuous in time).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from common import rotations as rot
from common.errors import UserError
from sim.interpolation import PoseSpace
from sim.keyframes import KeyframeSet
from sim.state import heading_frame


@dataclass(frozen=True)
class PhaseMap:
    """Distance travelled along one axis -> the phase of its cycle (eqs. 8, 9).

    ``stride`` metres per cycle. Without tables the phase is eq. 8's p(D / stride); with them
    it is ``phase`` at the fraction ``u`` of the cycle's travel covered (both increasing, from
    0 to 1), so that the stance foot keeps pace with the ground at every phase.
    """

    stride: float
    u: np.ndarray | None = None
    phase: np.ndarray | None = None

    def __call__(self, cycles: np.ndarray) -> np.ndarray:
        f = _p(cycles)
        return f if self.u is None else np.interp(f, self.u, self.phase)

    def travel(self, phase: np.ndarray) -> np.ndarray:
        """The inverse: the fraction of a cycle's travel at which ``phase`` is reached."""
        f = _p(phase)
        return f if self.u is None else np.interp(f, self.phase, self.u)


class Correspondence:
    """Stateful map R -> Q for N characters; ``update`` once per sample, in time order.

    ``maps`` are the (sideways, front) :class:`PhaseMap` (default: eq. 8 with the set's
    strides); ``shift`` (N, 2) cycles added to each character's (sideways, front) travel;
    ``max_rate`` (cycles/s), if given, caps how fast the cycles advance (the excess goes into
    ``shift``: past a person's cadence the stride lengthens instead).
    """

    def __init__(self, kset: KeyframeSet, n: int,
                 maps: tuple[PhaseMap, PhaseMap] | None = None,
                 max_rate: float | None = None) -> None:
        self.kset = kset
        self.n = n
        self.maps = maps or (PhaseMap(kset.stride_side), PhaseMap(kset.stride_front))
        self.max_rate = max_rate
        self.d_front = np.zeros(n)
        self.d_side = np.zeros(n)
        self.shift = np.zeros((n, 2))
        self._rate: np.ndarray | None = None  # (N, 2) last integrands (front, side)
        self._values = np.broadcast_to(kset.hub, (n, len(kset.dims))).copy()
        names = [d.name for d in kset.dims]
        self._slot = {k: names.index(k) for k in ("theta_x", "theta_z", "d_x", "d_z")
                      if k in names}

    def set(self, name: str, values: np.ndarray | float) -> None:
        """Drive a dimension the physics does not (an emotion's strength, §7)."""
        d = self.kset.dim(name)
        self._values[:, d] = self.kset.dims[d].wrap(values)

    def update(self, dt: float, rdot: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Integrate eqs. 6-7 over the last ``dt`` seconds and return q (N, D).

        ``rdot`` (N, 3) world velocity and ``theta`` (N, 3) = (θx, θy, θz) at the new sample.
        The first call only records the sample (the integrals start at zero).
        """
        exc, ezc = heading_frame(-theta[:, 1])  # ψ = −θy
        rate = np.column_stack([np.einsum("ij,ij->i", ezc, rdot),
                                np.einsum("ij,ij->i", exc, rdot)])
        if self._rate is not None:
            step = 0.5 * (self._rate + rate) * dt
            self.d_front += step[:, 0]
            self.d_side += step[:, 1]
            if self.max_rate is not None:
                cycles = step[:, ::-1] / np.array([m.stride for m in self.maps])
                most = self.max_rate * dt
                self.shift += np.clip(cycles, -most, most) - cycles
        self._rate = rate
        return self.coords(theta)

    def coords(self, theta: np.ndarray) -> np.ndarray:
        q = self._values.copy()
        dims, slot = self.kset.dims, self._slot
        for name, value in (
            ("theta_x", theta[:, 0]),
            ("theta_z", theta[:, 2]),
            ("d_x", self.maps[0](self.cycles()[:, 0])),
            ("d_z", self.maps[1](self.cycles()[:, 1])),
        ):
            if name in slot:
                q[:, slot[name]] = dims[slot[name]].wrap(value)
        return q


    def cycles(self) -> np.ndarray:
        """(N, 2) cycles travelled (sideways, front), shifts included."""
        return np.column_stack([self.d_side / self.maps[0].stride,
                                self.d_front / self.maps[1].stride]) + self.shift


def _p(x: np.ndarray) -> np.ndarray:
    """Equation 8."""
    return x - np.floor(x)


def behavior_indices(kset: KeyframeSet, names: Sequence[str]) -> np.ndarray:
    """Indices into the set's behaviours for behaviour names; an unknown one is a UserError."""
    table = {b: i for i, b in enumerate(kset.behaviors)}
    out = np.empty(len(names), dtype=int)
    for i, name in enumerate(names):
        if name not in table:
            raise UserError(f"{kset.path}: the set has no behaviour {name!r} "
                            f"(it has {', '.join(kset.behaviors)})")
        out[i] = table[name]
    return out


class Animator:
    """Poses of N characters over time: correspondence, interpolation and B cross-fades."""

    def __init__(self, space: PoseSpace, n: int, blend_time: float | None = None,
                 maps: tuple[PhaseMap, PhaseMap] | None = None,
                 max_rate: float | None = None) -> None:
        self.space = space
        self.kset = space.kset
        self.n = n
        self.correspondence = Correspondence(self.kset, n, maps, max_rate)
        self.blend_time = self.kset.blend_time if blend_time is None else blend_time
        self.weights: np.ndarray | None = None  # (N, nB) cross-fade weights, each in [0, 1]

    def update(self, dt: float, rdot: np.ndarray, theta: np.ndarray, behavior: np.ndarray
               ) -> np.ndarray:
        """Local joint rotations (N, J, 4) at the new sample; ``behavior`` (N,) set indices."""
        q = self.correspondence.update(dt, rdot, theta)
        target = np.zeros((self.n, len(self.kset.behaviors)))
        target[np.arange(self.n), behavior] = 1.0
        if self.weights is None or self.blend_time <= 0.0:
            self.weights = target
        else:
            step = dt / self.blend_time
            self.weights = np.clip(self.weights + np.where(target > 0, step, -step), 0.0, 1.0)
        return self.blend(q, self.weights)

    def blend(self, q: np.ndarray, weights: np.ndarray, space: PoseSpace | None = None
              ) -> np.ndarray:
        """Cross-fade the behaviours' poses at q with fade weights (N, nB) (of another set's
        ``space``: what it would show here)."""
        space = self.space if space is None else space
        w = weights * weights * (3.0 - 2.0 * weights)  # ease in and out
        w /= w.sum(axis=1, keepdims=True)
        main = np.argmax(w, axis=1)
        out = space.pose(q, main)
        mixing = np.flatnonzero(w.max(axis=1) < 1.0)
        if len(mixing) == 0:
            return out
        acc = out[mixing] * w[mixing, main[mixing], None, None]
        for b in range(w.shape[1]):
            others = mixing[(w[mixing, b] > 0.0) & (main[mixing] != b)]
            if len(others) == 0:
                continue
            pose = space.pose_in(q[others], b)
            ref = out[others]
            sign = np.where(np.sum(pose * ref, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
            rows = np.searchsorted(mixing, others)
            acc[rows] += w[others, b, None, None] * sign * pose
        out[mixing] = rot.normalize(acc)
        return out


def trajectory_poses(space: PoseSpace, traj: dict[str, np.ndarray], origin: str) -> np.ndarray:
    """Poses (rows, J, 4) for every row of a trajectory CSV (:func:`sim.trajectory.
    read_trajectory`), in its row order; each character is animated through time in order."""
    t, ids = traj["t"], traj["id"]
    times, uids = np.unique(t), np.unique(ids)
    n_t, n = len(times), len(uids)
    order = np.lexsort((ids, t))
    if len(t) != n_t * n or not (ids[order].reshape(n_t, n) == uids).all():
        raise UserError(f"{origin}: every character needs one row at every sample time "
                        f"({n} ids, {n_t} times, {len(t)} rows)")
    rdot = np.column_stack([traj["vx"], traj["vy"], traj["vz"]])[order].reshape(n_t, n, 3)
    theta = np.column_stack([traj["theta_x"], traj["theta_y"], traj["theta_z"]])
    theta = theta[order].reshape(n_t, n, 3)
    names, inverse = np.unique(traj["behavior"], return_inverse=True)
    try:
        behavior = behavior_indices(space.kset, list(names))[inverse][order].reshape(n_t, n)
    except UserError as exc:
        raise UserError(f"{origin}: {exc}") from None
    anim = Animator(space, n)
    out = np.empty((len(t), space.n_joints, 4))
    prev = times[0]
    for i, ti in enumerate(times):
        out[order[i * n:(i + 1) * n]] = anim.update(ti - prev, rdot[i], theta[i], behavior[i])
        prev = ti
    return out
