"""The pose at any point q of the keyframe space Q (paper §5.1), vectorised over characters.

The scheme, per value of B (values of B are separate subspaces; the AI's changes of B are
cross-faded over time by :class:`sim.correspondence.Animator`):

1. **Lines.** The 1-D animations that lie on the same line of Q (same B, same running
   dimension, same fixed coordinates: "fall forward" and "fall backward" both run along Θz at
   Dz = 0) are merged into one curve. A curve interpolates its keyframes with a C1 quaternion
   Catmull-Rom spline (non-uniform, in the tangent space of the segment's first keyframe, so
   it is exact at the keys, takes the shortest arc and stays unit length), or with slerp for
   ``interpolation = "linear"``. On a periodic dimension the curve is a closed loop (the walk
   cycle wraps from Dz = 0.999 to 0; Θx wraps at ±π); otherwise it holds its end poses.
2. **Layers.** Curves along the same dimension form a family (all the Θz falls). A family's
   contribution at q is a *delta*: each line's rotation away from its own value where it
   crosses the layers beneath it, ``Δ(t) = C(t0)⁻¹ C(t)``. A family whose lines sit at several
   values of another dimension (falls at walk phase 0 and 0.5) is layered on top of that
   dimension's family, and the line's crossing pose, if it has no keyframe there, is taken
   from the layers beneath (so a fall starts from the walk pose it crosses). The pose is
   ``R · Δ_1(q) · Δ_2(q) · …`` in layer order, with R the pose at the hub (every dimension at
   its default: the neutral stance). Between parallel lines of a family the deltas are
   blended with inverse-distance (Shepard) weights over the coordinates in which the lines
   differ, in rotation-vector space.
3. **Residual.** Keyframes the layers do not reproduce (single keyframes anywhere in Q,
   lines that cross nothing) are met exactly by a Gaussian radial-basis correction of the
   rotation vectors on top (solved at set load; absent when every residual is zero, as in
   the default set).

Why this scheme: §5.1 asks that tilting while walking give "a combination of both walking and
falling down". Composing deltas does exactly that (the legs keep the walk's phase while the
trunk and arms fall), where a plain scattered-data blend (RBF or nearest keyframes) would only
average the two poses and wash both out. The telescoping product is exact on every line (on
a line every other family's delta is the identity, and a line on top of another cancels the
pose beneath it), continuous everywhere (every term is continuous in q, the Shepard weights
included, and the loops close), and cheap: the curves are sampled at build time into dense
rotation-vector tables, so evaluating 1,000 characters is a few table lookups, one exp and one
quaternion product per family.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from common import rotations as rot
from sim.keyframes import SAME_POINT, Dimension, Keyframe, KeyframeSet

SAMPLES_PER_SEGMENT = 32
RBF_WIDTH = 0.15  # Gaussian width, in spans of each dimension
RESIDUAL_TOL = 1e-7  # rad: residuals under this need no correction


@dataclass
class _Line:
    """A curve sampled into a table of rotation-vector deltas along one dimension."""

    dim: Dimension
    anchor: np.ndarray  # (D,)
    coords: np.ndarray  # (M,) increasing
    delta: np.ndarray  # (M, J, 3)
    slope: np.ndarray = field(init=False)  # (M-1, J, 3) per unit coordinate

    def __post_init__(self) -> None:
        if len(self.coords) == 1:  # a single keyframe: constant
            self.coords = np.array([self.coords[0], self.coords[0] + 1.0])
            self.delta = np.repeat(self.delta, 2, axis=0)
        dc = np.diff(self.coords)
        self.slope = np.diff(self.delta, axis=0) / dc[:, None, None]

    def lookup(self, t: np.ndarray) -> np.ndarray:
        """Deltas (n, J, 3) at coordinates (n,) along the line."""
        c = self.coords
        if self.dim.periodic:
            t = c[0] + np.mod(t - c[0], self.dim.span)
        else:
            t = np.clip(t, c[0], c[-1])
        i = np.clip(np.searchsorted(c, t, side="right") - 1, 0, len(c) - 2)
        u = np.minimum(t - c[i], c[i + 1] - c[i])
        return self.delta[i] + u[:, None, None] * self.slope[i]


@dataclass
class _Family:
    dim: int
    lines: list[_Line]
    vary: list[int]  # dimensions in which the lines' anchors differ
    dims: list[Dimension]

    def weights(self, q: np.ndarray) -> np.ndarray:
        """(n, L) Shepard weights: 1 on a line, continuous, summing to 1."""
        n = len(q)
        if len(self.lines) == 1:
            return np.ones((n, 1))
        d2 = np.zeros((n, len(self.lines)))
        for v in self.vary:
            dim = self.dims[v]
            anchors = np.array([ln.anchor[v] for ln in self.lines])
            d2 += (dim.distance(q[:, v, None], anchors) / dim.span) ** 2
        on = d2 < 1e-18
        w = 1.0 / np.where(on, 1.0, d2)
        w = np.where(on.any(axis=1, keepdims=True), on.astype(float), w)
        return w / w.sum(axis=1, keepdims=True)

    def delta(self, q: np.ndarray) -> np.ndarray:
        s = self.weights(q)
        v = s[:, 0, None, None] * self.lines[0].lookup(q[:, self.dim])
        for i in range(1, len(self.lines)):
            v += s[:, i, None, None] * self.lines[i].lookup(q[:, self.dim])
        return v


@dataclass
class _Residual:
    """Gaussian RBF on rotation vectors that makes every keyframe exact."""

    dims: list[Dimension]
    centers: np.ndarray  # (K, E) embedded
    weights: np.ndarray  # (K, J*3)
    width: float

    def __call__(self, q: np.ndarray) -> np.ndarray:
        e = _embed(self.dims, q)
        d2 = ((e[:, None, :] - self.centers[None]) ** 2).sum(axis=2)
        phi = np.exp(-d2 / self.width**2)
        return (phi @ self.weights).reshape(len(q), -1, 3)


@dataclass
class _Behavior:
    hub_pose: np.ndarray  # (J, 4)
    families: list[_Family]
    residual: _Residual | None = None


class PoseSpace:
    """The interpolated pose function of a keyframe set: ``pose(q, b) -> (N, J, 4)``."""

    def __init__(self, kset: KeyframeSet, samples_per_segment: int = SAMPLES_PER_SEGMENT,
                 rbf_width: float = RBF_WIDTH) -> None:
        self.kset = kset
        self.n_joints = kset.skeleton.n_joints
        self._per_segment = samples_per_segment
        self._behaviors = [self._build(b, rbf_width) for b in range(len(kset.behaviors))]

    # -- evaluation ------------------------------------------------------------------------

    def pose(self, q: np.ndarray, b: np.ndarray | int) -> np.ndarray:
        """Local joint rotations (N, J, 4) at points q (N, D) with behaviours b (N,) or one."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        b = np.broadcast_to(np.asarray(b), (len(q),))
        out = np.empty((len(q), self.n_joints, 4))
        for bi in np.unique(b):
            m = b == bi
            out[m] = self.pose_in(q[m], int(bi))
        return out

    def pose_in(self, q: np.ndarray, b: int) -> np.ndarray:
        """Like :meth:`pose` for characters that all have behaviour ``b``."""
        return self._evaluate(self._behaviors[b], q)

    @staticmethod
    def _evaluate(beh: _Behavior, q: np.ndarray, upto: int | None = None) -> np.ndarray:
        out = np.broadcast_to(beh.hub_pose, (len(q),) + beh.hub_pose.shape)
        for fam in beh.families[:upto]:
            out = rot.mul(out, rot.exp(fam.delta(q)))
        if beh.residual is not None and upto is None:
            out = rot.mul(out, rot.exp(beh.residual(q)))
        return rot.normalize(out)

    # -- construction ----------------------------------------------------------------------

    def _build(self, b: int, rbf_width: float) -> _Behavior:
        kset = self.kset
        dims, hub = kset.dims, kset.hub
        lines = _group_lines(kset, b)
        order = _layer_order(kset, lines)
        beh = _Behavior(self._hub_pose(b, lines), [])
        for a in order:
            fam_lines = []
            for anchor, keys in lines[a]:
                cross = anchor.copy()
                cross[a] = hub[a]
                t = np.array([k.coords[a] for k in keys])
                poses = np.stack([k.quats for k in keys])
                smooth = all(k.smooth for k in keys)
                if not (dims[a].distance(t, hub[a]) < SAME_POINT).any():
                    below = self._evaluate(beh, cross[None], upto=len(beh.families))[0]
                    t = np.append(t, hub[a])
                    poses = np.concatenate((poses, below[None]))
                coords, quats = _sample_curve(dims[a], t, poses, smooth, self._per_segment)
                base = _table_at(dims[a], coords, quats, hub[a])
                delta = _unwrap(rot.log(rot.mul(rot.conj(base)[None], quats)))
                fam_lines.append(_Line(dims[a], anchor, coords, delta))
            anchors = np.array([ln.anchor for ln in fam_lines])
            vary = [v for v in range(len(dims)) if v != a
                    and (dims[v].distance(anchors[:, v], anchors[0, v]) > SAME_POINT).any()]
            beh.families.append(_Family(a, fam_lines, vary, dims))
        keys = [k for k in kset.keyframes if k.b == b]
        if keys:
            beh.residual = self._residual(beh, keys, rbf_width)
        return beh

    def _hub_pose(self, b: int, lines: dict[int, list]) -> np.ndarray:
        """The pose at the hub: a keyframe there, else a line through it, else the rest pose."""
        kset = self.kset
        hub = kset.hub
        for k in kset.keyframes:
            if k.b == b and _same_point(kset.dims, k.coords, hub):
                return k.quats
        for a, group in lines.items():
            for anchor, keys in group:
                if _same_point(kset.dims, anchor, hub):
                    t = np.array([k.coords[a] for k in keys])
                    poses = np.stack([k.quats for k in keys])
                    coords, quats = _sample_curve(kset.dims[a], t, poses,
                                                  all(k.smooth for k in keys), self._per_segment)
                    return _table_at(kset.dims[a], coords, quats, hub[a])
        rest = np.zeros((self.n_joints, 4))
        rest[:, 0] = 1.0
        return rest

    def _residual(self, beh: _Behavior, keys: list[Keyframe], width: float) -> _Residual | None:
        dims = self.kset.dims
        q = np.stack([k.coords for k in keys])
        target = np.stack([k.quats for k in keys])
        got = self._evaluate(beh, q)
        r = rot.log(rot.mul(rot.conj(got), target))
        if np.abs(r).max() < RESIDUAL_TOL:
            return None
        # one centre per distinct point (duplicates carry the same pose: checked on load)
        e = _embed(dims, q)
        _, first = np.unique(np.round(e / 1e-9), axis=0, return_index=True)
        e, r = e[np.sort(first)], r[np.sort(first)]
        d2 = ((e[:, None] - e[None]) ** 2).sum(axis=2)
        phi = np.exp(-d2 / width**2)
        w = np.linalg.solve(phi + 1e-12 * np.eye(len(e)), r.reshape(len(e), -1))
        return _Residual(dims, e, w, width)


@dataclass
class _LineKey:
    coords: np.ndarray
    quats: np.ndarray
    smooth: bool


def _group_lines(kset: KeyframeSet, b: int) -> dict[int, list[tuple[np.ndarray, list]]]:
    """dimension -> [(anchor, keys)] for the animations of behaviour b, merged per line."""
    out: dict[int, list[tuple[np.ndarray, list]]] = {}
    for anim in kset.animations:
        if anim.b != b:
            continue
        group = out.setdefault(anim.along, [])
        anchor = anim.anchor.copy()
        anchor[anim.along] = kset.hub[anim.along]
        keys = next((ks for a, ks in group if _same_point(kset.dims, a, anchor)), None)
        if keys is None:
            keys = []
            group.append((anchor, keys))
        for k in anim.keys:
            if not any(kset.dims[anim.along].distance(k.coords[anim.along],
                                                       o.coords[anim.along]) < SAME_POINT
                       for o in keys):
                keys.append(_LineKey(k.coords, k.quats, anim.smooth))
    return out


def _layer_order(kset: KeyframeSet, lines: dict[int, list]) -> list[int]:
    """Families in an order where a family sitting at several values of another comes after it.

    Family B depends on family A when one of B's lines is off the hub in A's dimension (B's
    deltas are taken relative to A's pose there). Ties keep the order of the set file; a
    cycle falls back to file order (the residual correction keeps the keyframes exact).
    """
    hub = kset.hub
    fams = list(lines)
    needs = {
        f: {g for g in fams if g != f and any(
            kset.dims[g].distance(anchor[g], hub[g]) > SAME_POINT for anchor, _ in lines[f])}
        for f in fams
    }
    order: list[int] = []
    while len(order) < len(fams):
        ready = [f for f in fams if f not in order and needs[f] <= set(order)]
        order.append(ready[0] if ready else next(f for f in fams if f not in order))
    return order


def _same_point(dims: list[Dimension], a: np.ndarray, b: np.ndarray) -> bool:
    return all(d.distance(x, y) < SAME_POINT for d, x, y in zip(dims, a, b, strict=True))


def _sample_curve(dim: Dimension, t: np.ndarray, poses: np.ndarray, smooth: bool, n: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Dense samples (M,), (M, J, 4) of the curve through keys at t (K,) with poses (K, J, 4).

    Each segment is a cubic Hermite in the tangent space of its first key, with non-uniform
    Catmull-Rom tangents, so the samples at u = 0 are the keys themselves.
    """
    order = np.argsort(t)
    t, poses = t[order], poses[order]
    k_count = len(t)
    if k_count == 1:
        return t, poses
    periodic = dim.periodic
    period = dim.span

    def key(i: int) -> tuple[float, np.ndarray]:
        if periodic:
            return t[i % k_count] + period * (i // k_count), poses[i % k_count]
        i = min(max(i, 0), k_count - 1)
        return t[i], poses[i]

    segments = k_count if periodic else k_count - 1
    u = np.linspace(0.0, 1.0, n, endpoint=False)[:, None, None]
    h10, h01, h11 = u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    coords, quats = [], []
    for s in range(segments):
        t0, a = key(s)
        t1, b = key(s + 1)
        dt = t1 - t0
        inv = rot.conj(a)
        p1 = rot.log(rot.mul(inv, b))
        if not smooth:
            v = u * p1
        else:
            has_prev, has_next = periodic or s > 0, periodic or s + 1 < k_count - 1
            if has_prev:
                tm, pm = key(s - 1)
                vm = rot.log(rot.mul(inv, pm))
                m0 = (p1 / dt * (t0 - tm) + (-vm) / (t0 - tm) * dt) / (t1 - tm)
            else:
                m0 = p1 / dt
            if has_next:
                t2, pn = key(s + 2)
                v2 = rot.log(rot.mul(inv, pn))
                m1 = (p1 / dt * (t2 - t1) + (v2 - p1) / (t2 - t1) * dt) / (t2 - t0)
            else:
                m1 = p1 / dt
            v = h10 * dt * m0 + h01 * p1 + h11 * dt * m1
        coords.append(t0 + u[:, 0, 0] * dt)
        quats.append(rot.mul(a[None], rot.exp(v)))
    t_end, p_end = key(segments)
    coords.append(np.array([t_end]))
    quats.append(p_end[None])
    return np.concatenate(coords), np.concatenate(quats)


def _table_at(dim: Dimension, coords: np.ndarray, quats: np.ndarray, t: float) -> np.ndarray:
    """The sampled curve's pose (J, 4) at coordinate t (nlerp between samples)."""
    if len(coords) == 1:
        return quats[0]
    tt = coords[0] + np.mod(t - coords[0], dim.span) if dim.periodic else np.clip(
        t, coords[0], coords[-1])
    i = int(np.clip(np.searchsorted(coords, tt, side="right") - 1, 0, len(coords) - 2))
    u = (tt - coords[i]) / (coords[i + 1] - coords[i])
    return rot.nlerp(quats[i], quats[i + 1], u)


def _unwrap(v: np.ndarray) -> np.ndarray:
    """Make rotation vectors (M, J, 3) continuous along M (the log flips its axis at pi)."""
    out = v.copy()
    for i in range(1, len(out)):
        cur = out[i]
        ang = np.linalg.norm(cur, axis=-1, keepdims=True)
        alt = cur - 2.0 * np.pi * cur / np.maximum(ang, 1e-12)
        closer = (np.linalg.norm(alt - out[i - 1], axis=-1)
                  < np.linalg.norm(cur - out[i - 1], axis=-1))
        out[i] = np.where(closer[:, None] & (ang > 1e-9), alt, cur)
    return out


def _embed(dims: list[Dimension], q: np.ndarray) -> np.ndarray:
    """Coordinates scaled to spans, periodic ones on circles (so the RBF sees the wrap)."""
    cols = []
    for i, d in enumerate(dims):
        x = (q[:, i] - d.lo) / d.span
        if d.periodic:
            cols += [np.cos(2 * np.pi * x) / (2 * np.pi), np.sin(2 * np.pi * x) / (2 * np.pi)]
        else:
            cols.append(x)
    return np.stack(cols, axis=1)
