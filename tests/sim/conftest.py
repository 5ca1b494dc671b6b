"""Shared simulated runs: one multi-character world runs every condition the tests need,
so the physics is simulated once per session instead of once per test."""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass, replace

import numpy as np
import pytest

from sim.config import SimConfig, load_sim_config
from sim.impacts import Impact
from sim.interpolation import PoseSpace
from sim.keyframes import load_keyframe_set
from sim.state import STATE_NAMES, tilt_angle
from sim.world import World


@dataclass
class Track:
    """Sampled history of one character."""

    t: np.ndarray
    r: np.ndarray
    v: np.ndarray
    theta: np.ndarray
    tilt: np.ndarray  # from the vertical (rad)
    state: list[str]
    trunk_on_floor: np.ndarray  # (T,) bool: the trunk touches the floor

    @property
    def speed(self) -> np.ndarray:
        return np.linalg.norm(self.v, axis=1)


def isolated(cfg: SimConfig) -> SimConfig:
    """Characters far apart and not colliding, so each reacts only to its own impacts."""
    return replace(cfg, world=replace(cfg.world, spacing=8.0, character_contacts=False))


def trunk_on_floor(world: World) -> np.ndarray:
    """(N,) whether each character's trunk touches the floor now."""
    d, lay = world.data, world.layout
    out = np.zeros(world.n, dtype=bool)
    geom = d.contact.geom[: d.ncon]
    if not len(geom):
        return out
    owner = np.full(world.model.ngeom, -1)
    owner[lay.char_geoms[:, 0]] = np.arange(world.n)
    other = np.where(geom[:, 0] == lay.floor_geom, geom[:, 1],
                     np.where(geom[:, 1] == lay.floor_geom, geom[:, 0], -1))
    who = owner[other[other >= 0]]
    out[who[who >= 0]] = True
    return out


def run_conditions(impacts: dict[Hashable, Impact], seconds: float,
                   every: int = 10) -> dict[Hashable, Track]:
    """All conditions as characters of one world, sampled every ``every`` steps."""
    cfg = isolated(load_sim_config())
    names = list(impacts)
    world = World(cfg, len(names))
    for i, name in enumerate(names):
        world.schedule_impact(replace(impacts[name], id=i))
    rows = []
    for k in range(int(round(seconds / world.dt))):
        world.step()
        if k % every == every - 1:
            s = world.state()
            rows.append((s.time, s.r.copy(), s.rdot.copy(), s.theta.copy(), tilt_angle(s.rot),
                         s.state.copy(), trunk_on_floor(world)))
    t = np.array([row[0] for row in rows])
    cols = [np.array([row[j] for row in rows]) for j in range(1, 7)]
    return {
        name: Track(t=t, r=cols[0][:, i], v=cols[1][:, i], theta=cols[2][:, i],
                    tilt=cols[3][:, i], state=[STATE_NAMES[k] for k in cols[4][:, i]],
                    trunk_on_floor=cols[5][:, i])
        for i, name in enumerate(names)
    }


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
