"""The MuJoCo model of a world: a floor, N characters (§6.1's rigid body) and extra objects.

MuJoCo runs directly in the paper's frame (y up, gravity along -y), so no axis conversion
exists anywhere in the project. Characters come first in body and free-joint order, which
lets the controller address them as contiguous slices.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from sim.config import SimConfig

# The plane geom's normal is its local z; this quaternion turns it to +y.
_FLOOR_QUAT = "0.70710678 -0.70710678 0 0"

# Collision bits: characters never collide with each other unless the config asks.
_CHAR_BIT, _FLOOR_BIT = 2, 1
_PROXY_BIT = 4  # haptic proxies touch characters and objects (the floor if asked), not each other


@dataclass(frozen=True)
class ProxyBody:
    """A haptic proxy (sim/coupling.py): a weightless sphere a handle drives."""

    radius: float = 0.05
    mass: float = 0.5
    position: tuple[float, float, float] = (0.0, 1.0, 0.5)
    friction: float = 0.3
    collide_floor: bool = False


@dataclass(frozen=True)
class ModelLayout:
    """Where the characters and objects live inside the compiled model."""

    n_characters: int
    char_body: np.ndarray  # (N,) body ids
    char_geoms: np.ndarray  # (N, G) geom ids of each character's collision geoms
    object_body: np.ndarray  # (K,) body ids of extra objects, config order
    floor_geom: int  # -1 without a floor
    proxy_body: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (H,)


def character_start_positions(cfg: SimConfig, n: int) -> np.ndarray:
    """(N, 3) start positions of the centres of mass: character 0 at the origin, the rest
    on a square grid ``spacing`` apart, filling +x (the characters' left) then +z rows."""
    side = int(np.ceil(np.sqrt(n)))
    i = np.arange(n)
    pos = np.zeros((n, 3))
    pos[:, 0] = (i % side) * cfg.world.spacing
    pos[:, 2] = (i // side) * cfg.world.spacing
    pos[:, 1] = cfg.character.com_height
    return pos


def build_mjcf(cfg: SimConfig, n_characters: int, proxies: Sequence[ProxyBody] = ()) -> str:
    """The MJCF XML of the whole world; proxies come last, after the objects."""
    ch = cfg.character
    mu = cfg.floor.friction
    contacts = cfg.world.character_contacts
    char_type = _CHAR_BIT | _FLOOR_BIT if contacts else _CHAR_BIT
    char_aff = _CHAR_BIT | _FLOOR_BIT if contacts else _FLOOR_BIT
    trunk_y = ch.trunk_center - ch.com_height
    foot_y = ch.foot_radius - ch.com_height
    parts = [
        '<mujoco model="interact">',
        f'<option timestep="{cfg.world.dt!r}" gravity="0 {-cfg.world.gravity!r} 0"'
        ' integrator="implicitfast" cone="elliptic"/>',
        "<worldbody>",
    ]
    if cfg.world.floor:
        parts.append(
            f'<geom name="floor" type="plane" size="0 0 1" quat="{_FLOOR_QUAT}"'
            f' friction="{mu!r} 0.005 0.0001" contype="{_FLOOR_BIT}"'
            f' conaffinity="{_CHAR_BIT | _FLOOR_BIT}"/>'
        )
    geom_common = (
        f'priority="1" condim="3" friction="{mu!r} 0.02 0.0001"'
        f' contype="{char_type}" conaffinity="{char_aff}"'
    )
    for i, p in enumerate(character_start_positions(cfg, n_characters).tolist()):
        parts += [
            f'<body name="char{i}" pos="{p[0]!r} {p[1]!r} {p[2]!r}">',
            "<freejoint/>",
            f'<inertial pos="0 0 0" mass="{ch.mass!r}"'
            f' diaginertia="{ch.inertia[0]!r} {ch.inertia[1]!r} {ch.inertia[2]!r}"/>',
            f'<geom name="char{i}_trunk" type="ellipsoid" pos="0 {trunk_y!r} 0"'
            f' size="{ch.trunk_half_width!r} {ch.trunk_half_height!r} {ch.trunk_half_depth!r}"'
            f" {geom_common}/>",
            f'<geom name="char{i}_feet" type="capsule" size="{ch.foot_radius!r}"'
            f' fromto="{-ch.foot_half_width!r} {foot_y!r} 0 {ch.foot_half_width!r} {foot_y!r} 0"'
            f" {geom_common}/>",
            "</body>",
        ]
    for obj in cfg.objects:
        size = " ".join(repr(v) for v in obj.size)
        x, y, z = obj.position
        parts += [
            f'<body name="obj_{obj.name}" pos="{x!r} {y!r} {z!r}">',
            "<freejoint/>",
            f'<geom type="{obj.shape}" size="{size}" mass="{obj.mass!r}"'
            f' friction="{obj.friction!r} 0.005 0.0001" contype="{_CHAR_BIT | _FLOOR_BIT}"'
            f' conaffinity="{_CHAR_BIT | _FLOOR_BIT}"/>',
            "</body>",
        ]
    for i, pr in enumerate(proxies):
        x, y, z = pr.position
        aff = _CHAR_BIT | (_FLOOR_BIT if pr.collide_floor else 0)
        parts += [
            f'<body name="proxy{i}" pos="{x!r} {y!r} {z!r}" gravcomp="1">',
            "<freejoint/>",
            f'<geom name="proxy{i}" type="sphere" size="{pr.radius!r}" mass="{pr.mass!r}"'
            f' friction="{pr.friction!r} 0.005 0.0001" contype="{_PROXY_BIT}"'
            f' conaffinity="{aff}"/>',
            "</body>",
        ]
    parts += ["</worldbody>", "</mujoco>"]
    return "\n".join(parts)


def build_model(cfg: SimConfig, n_characters: int, proxies: Sequence[ProxyBody] = ()
                ) -> tuple[mujoco.MjModel, ModelLayout]:
    model = mujoco.MjModel.from_xml_string(build_mjcf(cfg, n_characters, proxies))
    char_body = np.array(
        [model.body(f"char{i}").id for i in range(n_characters)], dtype=np.int64
    )
    char_geoms = np.array(
        [[model.geom(f"char{i}_trunk").id, model.geom(f"char{i}_feet").id]
         for i in range(n_characters)],
        dtype=np.int64,
    ).reshape(n_characters, 2)
    object_body = np.array([model.body(f"obj_{o.name}").id for o in cfg.objects], dtype=np.int64)
    floor = model.geom("floor").id if cfg.world.floor else -1
    proxy_body = np.array([model.body(f"proxy{i}").id for i in range(len(proxies))],
                          dtype=np.int64)
    layout = ModelLayout(n_characters, char_body, char_geoms, object_body, floor, proxy_body)
    return model, layout
