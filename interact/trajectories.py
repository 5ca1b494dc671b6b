"""Trajectories for ``render``, ``plot`` and ``pose``: from a trajectory CSV or a recording.

A CSV (``interact simulate`` / ``replay --out``) is read by :mod:`sim.trajectory`; a session
recording (MCAP) by :mod:`interact.recorder`. Both become a
:class:`render.trajectory.Trajectory`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from common.errors import UserError
from interact.channels import applied, state
from interact.recorder import read_recording
from interact.session_config import load_session_config
from render.trajectory import Trajectory
from sim.config import SimConfig, load_sim_config
from sim.trajectory import POSITION_LIMIT, read_trajectory


def load_trajectory(path: str | Path, allow_damaged: bool = False) -> Trajectory:
    """A trajectory CSV of ``interact simulate`` / ``interact replay``, or a session
    recording (``.mcap``; a damaged one only with ``allow_damaged``)."""
    p = Path(path)
    if not p.is_file():
        raise UserError(f"{p}: no such file")
    if p.suffix.lower() == ".mcap":
        return trajectory_from_recording(p, allow_damaged)
    return Trajectory.from_columns(read_trajectory(p), str(p))


def trajectory_from_recording(path: str | Path, allow_damaged: bool = False) -> Trajectory:
    """From a session recording (MCAP, interact/recorder.py): the ``/characters/state``
    samples, with each one's force from ``/forces/applied`` of the same tick."""
    rec = read_recording(path, topics={state.CHANNEL.topic, applied.CHANNEL.topic})
    rec.check_intact(allow_damaged)
    states = rec.topic(state.CHANNEL.topic)
    if not states:
        raise UserError(f"{path}: the recording has no {state.CHANNEL.topic} messages")
    n = len(states[0]["characters"])
    if any(len(m["characters"]) != n for m in states):
        raise UserError(f"{path}: the number of characters changes during the recording")
    ticks, forces, points = applied.character_forces(rec.topic(applied.CHANNEL.topic), n)
    row = {int(t): k for k, t in enumerate(ticks.tolist())}
    tn = len(states)
    force, point = np.zeros((tn, n, 3)), np.zeros((tn, n, 3))
    for k, m in enumerate(states):
        if m["tick"] in row:
            force[k], point[k] = forces[row[m["tick"]]], points[row[m["tick"]]]
    t = np.array([m.get("sim_time", m["t"]) for m in states], float)
    r, quat, rdot, theta = check_states(path, states)
    check_finite(path, states, "force", force)
    check_finite(path, states, "point", point, POSITION_LIMIT)
    quat /= np.maximum(np.linalg.norm(quat, axis=-1, keepdims=True), 1e-12)
    ids = np.array([c["id"] for c in states[0]["characters"]])
    return Trajectory(t, ids, r, quat, rdot, theta, force, point,
                      state.column(states, "state", object),
                      state.column(states, "behavior", object), str(path),
                      contacts=state.contacts_of(states))


def trajectory_config(path: str | Path, config: str | None = None) -> SimConfig:
    """The simulation config a trajectory was made with, as far as it is known: ``config``
    when given, else a recording's own (embedded in it), else the shipped default (a CSV
    does not say)."""
    if config is None and Path(path).suffix.lower() == ".mcap":
        rec = read_recording(path, topics=set())
        return load_session_config(None, rec.session.get("config_toml", ""),
                                   origin=f"{path} (recorded config)")[0]
    return load_sim_config(config)


def check_states(path: str | Path, states: list[dict]) -> tuple[np.ndarray, ...]:
    """``r``, ``quat``, ``rdot``, ``theta`` of /characters/state messages as (T, N, .)
    arrays, refused (naming the tick) where not finite or a position beyond
    :data:`sim.trajectory.POSITION_LIMIT`, as a trajectory CSV's row is."""
    out = []
    for name in ("r", "quat", "rdot", "theta"):
        v = state.column(states, name, float)
        check_finite(path, states, name, v, POSITION_LIMIT if name == "r" else np.inf)
        out.append(v)
    return tuple(out)


def check_finite(path: str | Path, states: list[dict], name: str, v: np.ndarray,
                 limit: float = np.inf) -> None:
    bad = np.flatnonzero(~(np.abs(v) <= limit).reshape(len(states), -1).all(axis=1))
    if len(bad):
        beyond = f" or beyond {limit:g} m" if np.isfinite(limit) else ""
        raise UserError(f"{path}: {state.CHANNEL.topic} at tick {states[int(bad[0])]['tick']}: "
                        f"{name} is not finite{beyond}")
