"""The MuJoCo model of a world: a floor, N characters (§6.1's rigid body) and extra objects.

MuJoCo runs directly in the paper's frame (y up, gravity along -y), so no axis conversion
exists anywhere in the project. Characters come first in body and free-joint order, which
lets the controller address them as contiguous slices.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from common.errors import ConfigError
from sim.body import BodyShape
from sim.config import SimConfig

_mujoco_log = logging.getLogger("mujoco")
last_warning: list[str] = [""]
"""The text of MuJoCo's latest warning; :class:`sim.world.World` puts it in its error."""


def _on_warning(message: str) -> None:
    """MuJoCo's warnings go to the log, never to ``MUJOCO_LOG.TXT`` in the working
    directory (its default); the world stops on them (sim.world.World.step)."""
    last_warning[0] = message
    _mujoco_log.info("%s", message)


mujoco.set_mju_user_warning(_on_warning)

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


def _num(*values: float) -> str:
    """MJCF numbers: ``repr`` keeps every float exactly."""
    return " ".join(repr(float(v)) for v in values)


def build_mjcf(cfg: SimConfig, n_characters: int, proxies: Sequence[ProxyBody] = ()) -> str:
    """The MJCF XML of the whole world; proxies come last, after the objects. Built as an
    element tree, so names and values from a config are attribute values, never markup."""
    ch = cfg.character
    mu = cfg.floor.friction
    contacts = cfg.world.character_contacts
    char_type = _CHAR_BIT | _FLOOR_BIT if contacts else _CHAR_BIT
    char_aff = _CHAR_BIT | _FLOOR_BIT if contacts else _FLOOR_BIT
    shape = BodyShape.of_character(ch)
    feet_x, feet_y, _ = shape.feet_center
    root = ET.Element("mujoco", model="interact")
    ET.SubElement(root, "option", timestep=repr(cfg.world.dt),
                  gravity=_num(0, -cfg.world.gravity, 0), integrator="implicitfast",
                  cone="elliptic")
    world = ET.SubElement(root, "worldbody")
    if cfg.world.floor:
        ET.SubElement(world, "geom", name="floor", type="plane", size="0 0 1", quat=_FLOOR_QUAT,
                      friction=_num(mu, 0.005, 0.0001), contype=str(_FLOOR_BIT),
                      conaffinity=str(_CHAR_BIT | _FLOOR_BIT))
    geom_common = {"priority": "1", "condim": "3", "friction": _num(mu, 0.02, 0.0001),
                   "contype": str(char_type), "conaffinity": str(char_aff)}
    for i, p in enumerate(character_start_positions(cfg, n_characters).tolist()):
        body = ET.SubElement(world, "body", name=f"char{i}", pos=_num(*p))
        ET.SubElement(body, "freejoint")
        ET.SubElement(body, "inertial", pos="0 0 0", mass=repr(ch.mass),
                      diaginertia=_num(*ch.inertia))
        ET.SubElement(body, "geom", name=f"char{i}_trunk", type="ellipsoid",
                      pos=_num(*shape.trunk_center), size=_num(*shape.trunk_half),
                      **geom_common)
        half = shape.feet_half_length
        ET.SubElement(body, "geom", name=f"char{i}_feet", type="capsule",
                      size=repr(shape.feet_radius),
                      fromto=_num(feet_x - half, feet_y, 0, feet_x + half, feet_y, 0),
                      **geom_common)
    for obj in cfg.objects:
        body = ET.SubElement(world, "body", name=f"obj_{obj.name}", pos=_num(*obj.position))
        ET.SubElement(body, "freejoint")
        ET.SubElement(body, "geom", type=obj.shape, size=_num(*obj.size), mass=repr(obj.mass),
                      friction=_num(obj.friction, 0.005, 0.0001),
                      contype=str(_CHAR_BIT | _FLOOR_BIT), conaffinity=str(_CHAR_BIT | _FLOOR_BIT))
    for i, pr in enumerate(proxies):
        aff = _CHAR_BIT | (_FLOOR_BIT if pr.collide_floor else 0)
        body = ET.SubElement(world, "body", name=f"proxy{i}", pos=_num(*pr.position),
                             gravcomp="1")
        ET.SubElement(body, "freejoint")
        ET.SubElement(body, "geom", name=f"proxy{i}", type="sphere", size=repr(pr.radius),
                      mass=repr(pr.mass), friction=_num(pr.friction, 0.005, 0.0001),
                      contype=str(_PROXY_BIT), conaffinity=str(aff))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def build_model(cfg: SimConfig, n_characters: int, proxies: Sequence[ProxyBody] = ()
                ) -> tuple[mujoco.MjModel, ModelLayout]:
    try:
        model = mujoco.MjModel.from_xml_string(build_mjcf(cfg, n_characters, proxies))
    except ValueError as exc:  # what the config checks did not foresee, as one line
        raise ConfigError(f"{cfg.source}: MuJoCo refused the world: "
                          f"{' '.join(str(exc).split())}") from None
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
