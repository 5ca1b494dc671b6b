"""Shared simulated runs: one multi-character world runs every condition the tests need,
so the physics is simulated once per session instead of once per test."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

from sim.config import SimConfig, load_sim_config
from sim.impacts import Impact
from sim.interpolation import PoseSpace
from sim.keyframes import load_keyframe_set
from sim.state import STATE_NAMES
from sim.world import World


@dataclass
class Track:
    """Sampled history (100 Hz) of one character."""

    t: np.ndarray
    r: np.ndarray
    theta: np.ndarray
    speed: np.ndarray
    state: list[str]


def isolated(cfg: SimConfig) -> SimConfig:
    """Characters far apart and not colliding, so each reacts only to its own impacts."""
    return replace(cfg, world=replace(cfg.world, spacing=8.0, character_contacts=False))


def run_conditions(impacts: dict[str, Impact], seconds: float) -> dict[str, Track]:
    cfg = isolated(load_sim_config())
    names = list(impacts)
    world = World(cfg, len(names))
    for i, name in enumerate(names):
        world.schedule_impact(replace(impacts[name], id=i))
    rows = []
    for k in range(int(round(seconds / world.dt))):
        world.step()
        if k % 10 == 9:
            s = world.state()
            rows.append((s.time, s.r.copy(), s.theta.copy(), np.linalg.norm(s.rdot, axis=1),
                         s.state.copy()))
    t = np.array([row[0] for row in rows])
    out = {}
    for i, name in enumerate(names):
        out[name] = Track(
            t=t,
            r=np.array([row[1][i] for row in rows]),
            theta=np.array([row[2][i] for row in rows]),
            speed=np.array([row[3][i] for row in rows]),
            state=[STATE_NAMES[row[4][i]] for row in rows],
        )
    return out


def push(force: float, h: float = 1.0, pos: float = 0.0, dir: float = 0.0) -> Impact:
    return Impact(at=0.5, force=force, duration=0.1, h=h, pos_deg=pos, dir_deg=dir)


HEIGHTS = (0.0, 0.3, 0.6, 0.8, 1.0, 1.2, 1.4)


@pytest.fixture(scope="session")
def push_heights() -> tuple[float, ...]:
    return HEIGHTS


@pytest.fixture
def isolated_config() -> SimConfig:
    return isolated(load_sim_config())


@pytest.fixture(scope="session")
def paper_runs() -> dict[str, Track]:
    cfg = load_sim_config()
    conditions = {
        "weak_front": push(cfg.impacts.weak),
        "strong_front": push(cfg.impacts.strong),
        "weak_turn_plus": push(cfg.impacts.weak, dir=45.0),
        "weak_turn_minus": push(cfg.impacts.weak, dir=-45.0),
        "strong_turn_plus": push(cfg.impacts.strong, dir=45.0),
        "strong_turn_minus": push(cfg.impacts.strong, dir=-45.0),
    }
    for h in HEIGHTS:
        conditions[f"height_{h}"] = push(cfg.impacts.weak, h=h)
    return run_conditions(conditions, seconds=12.5)


@pytest.fixture(scope="module")
def kset():
    """The shipped keyframe set (configs/keyframes/paper.toml)."""
    return load_keyframe_set()


@pytest.fixture(scope="module")
def space(kset):
    return PoseSpace(kset)
