"""A session at a glance: forces, tilt and controller state over time (matplotlib, Agg).

Reads one of our MCAP recordings or a trajectory CSV (``interact simulate`` / ``replay
--out``). Panels: the external force on each character (magnitude, and the horizontal
components), its tilt θx (sideways) and θz (forward) in degrees and heading θy, and its
controller state and behaviour as coloured bands; device gaps (disconnected → reconnected)
are shaded on every panel.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from common.errors import UserError
from sim.state import BEHAVIOR_NAMES, STATE_NAMES

STATE_COLORS = {"upright": "#4caf50", "falling": "#ff9800", "fallen": "#f44336",
                "standing_up": "#2196f3"}
BEHAVIOR_COLORS = {"walk_and_fall": "#9e9e9e", "stand_up": "#673ab7"}


class Series:
    """Per-character time series: t (T,), force (T, N, 3), theta (T, N, 3), state/behavior
    (T, N) names; gaps as (start, end) times."""

    def __init__(self, t, force, theta, state, behavior, gaps, title) -> None:
        self.t, self.force, self.theta = t, force, theta
        self.state, self.behavior, self.gaps, self.title = state, behavior, gaps, title

    @property
    def n(self) -> int:
        return self.theta.shape[1]


def series_from_recording(path: str | Path, allow_damaged: bool = False) -> Series:
    from interact.channels import applied, events, state
    from interact.recorder import read_recording
    from interact.trajectories import check_states

    rec = read_recording(path, topics={state.CHANNEL.topic, applied.CHANNEL.topic,
                                       events.CHANNEL.topic})
    rec.check_intact(allow_damaged)
    states = rec.topic(state.CHANNEL.topic)
    if not states:
        raise UserError(f"{path}: no {state.CHANNEL.topic} messages to plot")
    t = np.array([m["sim_time"] for m in states])
    n = len(states[0]["characters"])
    theta = check_states(path, states)[3]
    states_of, behavior = state.column(states, "state"), state.column(states, "behavior")
    # forces: per tick while acting; sample-and-hold onto the state times
    dt = float(rec.session.get("dt", "0.001"))
    ticks, fv, _ = applied.character_forces(rec.topic(applied.CHANNEL.topic), n)
    ft = (ticks + 1) * dt
    force = np.zeros((len(t), n, 3))
    if len(ft):
        idx = np.searchsorted(ft, t + 1e-9, side="right") - 1
        ok = idx >= 0
        force[ok] = fv[idx[ok]]
    gaps = []
    down: dict[int, float] = {}
    for e in rec.topic(events.CHANNEL.topic):
        if e["kind"] in ("disconnected", "error") and e.get("device") is not None:
            down.setdefault(e["device"], e["tick"] * dt)
        elif e["kind"] == "reconnected" and e.get("device") in down:
            gaps.append((down.pop(e["device"]), e["tick"] * dt))
    end = t[-1] if len(t) else 0.0
    gaps += [(s, end) for s in down.values()]
    title = f"{Path(path).name}: {rec.session.get('source', '')}"
    if rec.truncated:
        title += " (cut short)"
    return Series(t, force, theta, states_of, behavior, gaps, title)


def series_from_trajectory(path: str | Path) -> Series:
    from sim.trajectory import read_trajectory

    cols = read_trajectory(path)
    ids = np.unique(cols["id"])
    n = len(ids)
    if n == 0:
        raise UserError(f"{path}: no rows to plot")
    rows = len(cols["t"]) // n
    order = np.lexsort((cols["id"], cols["t"]))[: rows * n]

    def grid(names: list[str]) -> np.ndarray:
        return np.stack([cols[c][order].reshape(rows, n) for c in names], axis=-1)

    t = cols["t"][order].reshape(rows, n)[:, 0]
    force = grid(["fx", "fy", "fz"]) if "fx" in cols else np.zeros((rows, n, 3))
    theta = grid(["theta_x", "theta_y", "theta_z"])
    state = cols["state"][order].reshape(rows, n)
    behavior = cols["behavior"][order].reshape(rows, n)
    return Series(t, force, theta, state, behavior, [], Path(path).name)


def plot(series: Series, out: str | Path, max_characters: int = 6) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    s = series
    n = min(s.n, max_characters)
    fig, axes = plt.subplots(4, 1, figsize=(11, 9), sharex=True,
                             gridspec_kw={"height_ratios": [3, 3, 2, 1.2 + 0.35 * n]})
    ax_f, ax_tilt, ax_head, ax_state = axes
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i in range(n):
        c = colors[i % len(colors)]
        mag = np.linalg.norm(s.force[:, i], axis=1)
        ax_f.plot(s.t, mag, color=c, lw=1.4, label=f"#{i} |F|")
        ax_f.plot(s.t, s.force[:, i, 0], color=c, lw=0.8, ls="--", label=f"#{i} Fx")
        ax_f.plot(s.t, s.force[:, i, 2], color=c, lw=0.8, ls=":", label=f"#{i} Fz")
        ax_tilt.plot(s.t, np.degrees(s.theta[:, i, 0]), color=c, lw=0.9, ls="--",
                     label=f"#{i} θx (side)")
        ax_tilt.plot(s.t, np.degrees(s.theta[:, i, 2]), color=c, lw=1.4,
                     label=f"#{i} θz (forward)")
        ax_head.plot(s.t, np.degrees(s.theta[:, i, 1]), color=c, lw=1.2, label=f"#{i} θy")
    ax_f.set_ylabel("external force (N)")
    ax_tilt.set_ylabel("tilt (deg)")
    ax_head.set_ylabel("heading θy (deg)")
    for ax in (ax_f, ax_tilt, ax_head):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=3)
    # controller state (upper half of each row) and behaviour (lower half)
    edges = np.append(s.t, s.t[-1] + (s.t[-1] - s.t[-2] if len(s.t) > 1 else 0.01))
    for i in range(n):
        for names, table, y0 in ((s.state[:, i], STATE_COLORS, i + 0.5),
                                 (s.behavior[:, i], BEHAVIOR_COLORS, i + 0.1)):
            change = np.flatnonzero(np.r_[True, names[1:] != names[:-1]])
            bounds = np.append(change, len(names))
            for a, b in zip(bounds[:-1], bounds[1:], strict=True):
                ax_state.broken_barh([(edges[a], edges[b] - edges[a])], (y0, 0.38),
                                     color=table.get(str(names[a]), "#000000"))
    ax_state.set_yticks([i + 0.5 for i in range(n)], [f"#{i}" for i in range(n)])
    ax_state.set_ylim(0, n)
    ax_state.set_ylabel("state / B")
    ax_state.set_xlabel("simulated time (s)")
    handles = [Patch(color=STATE_COLORS[k], label=k) for k in STATE_NAMES] + \
        [Patch(color=BEHAVIOR_COLORS[k], label=f"B: {k}") for k in BEHAVIOR_NAMES]
    ax_state.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.45),
                    ncol=6, fontsize=7)
    for a, b in s.gaps:
        for ax in axes:
            ax.axvspan(a, b, color="#000000", alpha=0.12, lw=0)
    if s.gaps:
        ax_f.text(s.gaps[0][0], ax_f.get_ylim()[1] * 0.9, " device gap", fontsize=7)
    more = f" (first {n} of {s.n} characters)" if s.n > n else ""
    fig.suptitle(s.title + more, fontsize=10)
    fig.tight_layout()
    out = Path(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=110)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot write: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return out
