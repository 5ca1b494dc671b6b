"""Figure 8 of the paper for any keyframe set: where its keyframes sit in Q, and a reaction's
path through Q over them (matplotlib, Agg).

One row of panels per behaviour B, one panel per plane: (Θx, Θz) and (Dx, Dz) for the
paper's space (a set with other dimensions gets its dimensions in pairs). An animation that
runs along a dimension of the plane is a line with its keyframes marked; one that runs
along another dimension crosses the plane in a point, drawn as a cross (where the falls
leave the walk cycle). With a trajectory, each character's path q(t) through Q, from the
correspondence function exactly as the renderer computes it, is drawn over the behaviour it
is in at each moment, coloured by time, so one sees which keyframes a push visits.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from common.errors import UserError
from render.trajectory import Trajectory
from sim.keyframes import Animation, KeyframeSet

PAPER_PLANES = (("theta_x", "theta_z"), ("d_x", "d_z"))
PERIODIC_PAD = 0.05  # of a span: the margin round each axis
LINE_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
               "#bcbd22", "#ff7f0e", "#7f7f7f")


def planes(kset: KeyframeSet) -> list[tuple[int, int]]:
    """The (horizontal, vertical) dimension pairs to draw."""
    names = [d.name for d in kset.dims]
    if all(n in names for pair in PAPER_PLANES for n in pair):
        return [(names.index(a), names.index(b)) for a, b in PAPER_PLANES]
    idx = list(range(len(names)))
    if len(idx) % 2:
        idx.append(idx[-1] if len(idx) == 1 else idx[0])
    return [(idx[i], idx[i + 1]) for i in range(0, len(idx), 2)]


def q_path(kset: KeyframeSet, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Each character's point of Q at each sample, (T, N, D), and its behaviour (T, N) as
    set indices: the correspondence function run over the trajectory in time order."""
    from sim.correspondence import Correspondence, behavior_indices

    corr = Correspondence(kset, len(traj.ids))
    q = np.empty((len(traj.t), len(traj.ids), len(kset.dims)))
    b = np.empty((len(traj.t), len(traj.ids)), dtype=int)
    prev = traj.t[0]
    for i, t in enumerate(traj.t):
        q[i] = corr.update(float(t - prev), traj.rdot[i], traj.theta[i])
        try:
            b[i] = behavior_indices(kset, list(traj.behavior[i]))
        except UserError as exc:
            raise UserError(f"{traj.source}: {exc}") from None
        prev = t
    return q, b


def _shown(kset: KeyframeSet, d: int, v: np.ndarray | float) -> np.ndarray:
    """Coordinates in the file's units (degrees for angles)."""
    return np.asarray(v, float) / kset.dims[d].scale


def _axis_label(kset: KeyframeSet, d: int) -> str:
    dim = kset.dims[d]
    return dim.name + (" (deg)" if dim.unit == "deg" else "")


def _broken(kset: KeyframeSet, plane: tuple[int, int], q: np.ndarray, keep: np.ndarray
            ) -> np.ndarray:
    """(T, 2) points of a path in a plane (file units) with NaN where it leaves ``keep``
    or wraps round a periodic dimension, so no line is drawn across the jump."""
    pts = np.stack([_shown(kset, d, q[:, d]) for d in plane], axis=1)
    for k, d in enumerate(plane):
        dim = kset.dims[d]
        if dim.periodic:  # the last stretch of a period is drawn where it equally is, at
            lo, span = dim.lo / dim.scale, dim.span / dim.scale  # the start (d = 0.99 at -0.01)
            pts[:, k] = lo - PERIODIC_PAD * span + np.mod(pts[:, k] - lo + PERIODIC_PAD * span,
                                                          span)
    pts[~keep] = np.nan
    jump = np.zeros(len(pts), bool)
    for k, d in enumerate(plane):
        span = kset.dims[d].span / kset.dims[d].scale
        jump[1:] |= np.abs(np.diff(pts[:, k])) > span / 2
    out = pts.copy()
    out[jump] = np.nan  # the point after a wrap starts the next piece
    return out


def _draw_animation(ax, kset: KeyframeSet, plane: tuple[int, int], anim: Animation,
                    color: str, labels: dict, crossings: dict) -> None:
    """One animation in one plane: its line and keyframes, or the point where it crosses
    the plane. Names of lines drawn on top of each other (a fall and its mirror image at
    the other stride phase) and of crossings at one point are gathered to print once."""
    h, v = plane
    coords = np.array([k.coords for k in anim.keys])
    if anim.along in plane:
        order = np.argsort(coords[:, anim.along])
        x, y = _shown(kset, h, coords[order, h]), _shown(kset, v, coords[order, v])
        ax.plot(x, y, "-", color=color, lw=2, alpha=0.8, zorder=2)
        ax.plot(x, y, "o", color=color, ms=6, mec="white", mew=0.8, zorder=8)
        end = -1 if abs(x[-1]) + abs(y[-1]) >= abs(x[0]) + abs(y[0]) else 0
        key = tuple(np.round(np.concatenate([x, y]), 6))
        labels.setdefault(key, [(float(x[end]), float(y[end])), color, []])[2].append(anim.name)
    else:
        at = (round(float(_shown(kset, h, anim.anchor[h])), 6),
              round(float(_shown(kset, v, anim.anchor[v])), 6))
        crossings.setdefault(at, []).append(anim.name)


def plot_keyframes(kset: KeyframeSet, out: str | Path, traj: Trajectory | None = None,
                   title: str | None = None) -> Path:
    """Write the figure to ``out`` (PNG, or any format matplotlib knows by suffix)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    ps = planes(kset)
    nb = len(kset.behaviors)
    fig, axes = plt.subplots(nb, len(ps), figsize=(5.2 * len(ps), 4.6 * nb), squeeze=False)
    path = q_path(kset, traj) if traj is not None else None
    norm = plt.Normalize(float(traj.t[0]), float(traj.t[-1])) if traj is not None else None
    mappable = None
    for b in range(nb):
        anims = [a for a in kset.animations if a.b == b]
        for col, plane in enumerate(ps):
            ax = axes[b, col]
            crossings: dict[tuple[float, float], list[str]] = {}
            labels: dict[tuple, list] = {}
            for i, a in enumerate(anims):
                _draw_animation(ax, kset, plane, a, LINE_COLORS[i % len(LINE_COLORS)],
                                labels, crossings)
            for at, color, names in labels.values():
                ax.annotate("\n".join(names), at, textcoords="offset points", xytext=(5, 4),
                            fontsize=7, color=color, zorder=5)
            for (x, y), names in crossings.items():
                ax.plot([x], [y], "x", color="#444444", ms=8, mew=1.6, zorder=3)
                ax.annotate("\n".join(names), (x, y), textcoords="offset points",
                            xytext=(6, -4), fontsize=6, color="#555555", va="top", zorder=5)
            singles = np.array([k.coords for k in kset.singles if k.b == b])
            if len(singles):
                ax.plot(_shown(kset, plane[0], singles[:, plane[0]]),
                        _shown(kset, plane[1], singles[:, plane[1]]), "D", color="black",
                        ms=5, zorder=4, label="single keyframes")
            if path is not None:
                q, bs = path
                for c in range(q.shape[1]):
                    pts = _broken(kset, plane, q[:, c], bs[:, c] == b)
                    seg = np.stack([pts[:-1], pts[1:]], axis=1)
                    ok = np.isfinite(seg).all(axis=(1, 2))
                    if not ok.any():
                        continue
                    lc = LineCollection(seg[ok], cmap="viridis", norm=norm, lw=3, alpha=0.85,
                                        zorder=6)
                    lc.set_array(traj.t[1:][ok])
                    mappable = ax.add_collection(lc)
                    first = np.flatnonzero(np.isfinite(pts).all(axis=1))[0]
                    ax.plot(*pts[first], "o", color="black", ms=4, zorder=7)
            for k, d in enumerate(plane):
                dim = kset.dims[d]
                lo, hi = _shown(kset, d, dim.lo), _shown(kset, d, dim.hi)
                pad = PERIODIC_PAD * (hi - lo)
                (ax.set_xlim if k == 0 else ax.set_ylim)(lo - pad, hi + pad)
            ax.set_xlabel(_axis_label(kset, plane[0]))
            ax.set_ylabel(_axis_label(kset, plane[1]))
            ax.axhline(0, color="#cccccc", lw=0.6, zorder=1)
            ax.axvline(0, color="#cccccc", lw=0.6, zorder=1)
            ax.set_title(f"B = {kset.behaviors[b]}: ({kset.dims[plane[0]].name}, "
                         f"{kset.dims[plane[1]].name})", fontsize=10)
            ax.grid(True, lw=0.3, alpha=0.5)
    if mappable is not None:
        fig.colorbar(mappable, ax=axes, shrink=0.6, label="t (s) of the reaction's path")
    fig.suptitle(title or f"{Path(kset.path).name}: {len(kset.animations)} animations, "
                 f"{len(kset.keyframes)} keyframes"
                 + (f"; path of {Path(traj.source).name}" if traj is not None else ""))
    out = Path(out)
    try:
        fig.savefig(out, dpi=110)
    except (OSError, ValueError) as exc:
        raise UserError(f"--out {out}: cannot write the plot: {exc}") from None
    finally:
        plt.close(fig)
    return out
