"""The simulation's configuration: typed, validated views of a TOML file like configs/paper.toml.

Every number the physics, controller and AI use lives here, so an experiment is one file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from common.configfile import Section, load_toml, resolve_config
from common.errors import ConfigError

DEFAULT_CONFIG = "paper.toml"


@dataclass(frozen=True)
class WorldConfig:
    dt: float = 0.001
    gravity: float = 9.81
    spacing: float = 2.0
    floor: bool = True
    character_contacts: bool = True


@dataclass(frozen=True)
class FloorConfig:
    friction: float = 0.8


@dataclass(frozen=True)
class CharacterConfig:
    height: float = 1.5
    mass: float = 40.0
    inertia: tuple[float, float, float] = (10.0, 10.0, 10.0)
    com_height: float = 0.8
    trunk_half_width: float = 0.24
    trunk_half_depth: float = 0.15
    trunk_bottom: float = 0.1
    foot_radius: float = 0.05
    foot_half_width: float = 0.12

    @property
    def trunk_half_height(self) -> float:
        return (self.height - self.trunk_bottom) / 2

    @property
    def trunk_center(self) -> float:
        """Height of the trunk ellipsoid's centre above the soles."""
        return self.trunk_bottom + self.trunk_half_height


@dataclass(frozen=True)
class ControllerConfig:
    enabled: bool = True
    q_velocity: float = 40.0
    q_tilt: float = 400.0
    q_tilt_rate: float = 10.0
    r_force: float = 0.0005
    r_torque: float = 0.002
    max_leg_force: float = 220.0
    min_leg_force: float = 0.0
    cop_front: float = 0.14
    cop_back: float = 0.07
    cop_side: float = 0.10
    yaw_kp: float = 60.0
    yaw_kd: float = 40.0
    yaw_torque_arm: float = 0.10
    fall_tilt: float = math.radians(22.0)
    recover_tilt: float = math.radians(6.0)
    lying_tilt: float = math.radians(55.0)
    rest_speed: float = 0.08
    rest_rate: float = 0.4
    brake_kd: float = 120.0
    brake_rot_kd: float = 4.0
    lying_kp: float = 150.0
    lying_kd: float = 40.0
    stand_duration: float = 2.5
    stand_kp: float = 600.0
    stand_kd: float = 120.0
    stand_position_kp: float = 800.0
    stand_position_kd: float = 300.0
    upright_tilt: float = math.radians(4.0)


@dataclass(frozen=True)
class AIConfig:
    fallen_wait: float = 1.0
    give_up_side_tilt: float = math.radians(35.0)
    give_up_slide_speed: float = 0.15
    give_up_slide_distance: float = 0.25
    walk_speed: float = 0.8
    walk_gain: float = 1.0
    arrive_radius: float = 0.05


@dataclass(frozen=True)
class ImpactPresets:
    weak: float = 100.0
    strong: float = 600.0
    duration: float = 0.1


@dataclass(frozen=True)
class ObjectConfig:
    """An extra rigid body in the world (a box or a ball) that characters and proxies touch."""

    name: str
    shape: str  # "box" or "sphere"
    size: tuple[float, ...]  # box: half extents (3); sphere: (radius,)
    mass: float
    position: tuple[float, float, float]
    friction: float


@dataclass(frozen=True)
class SimConfig:
    world: WorldConfig = field(default_factory=WorldConfig)
    floor: FloorConfig = field(default_factory=FloorConfig)
    character: CharacterConfig = field(default_factory=CharacterConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    ai: AIConfig = field(default_factory=AIConfig)
    impacts: ImpactPresets = field(default_factory=ImpactPresets)
    objects: tuple[ObjectConfig, ...] = ()
    source: str = "(built-in defaults)"
    text: str = ""  # the TOML as read, kept so recordings can embed it


def load_sim_config(path: str | Path | None = None) -> SimConfig:
    """Read and validate a simulation config; ``None`` means configs/paper.toml."""
    p = resolve_config(path, DEFAULT_CONFIG)
    root = load_toml(p)
    cfg = config_from_section(root)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read: {exc}") from None
    return replace(cfg, source=str(p), text=text)


def config_from_section(root: Section) -> SimConfig:
    """Build a SimConfig from a parsed TOML root; missing keys take the paper's defaults."""
    d = SimConfig()
    w = root.table("world")
    world = WorldConfig(
        dt=w.float("dt", d.world.dt, min=1e-5, max=0.02),
        gravity=w.float("gravity", d.world.gravity, min=0.0, max=100.0),
        spacing=w.float("spacing", d.world.spacing, min=0.1),
        floor=w.bool("floor", d.world.floor),
        character_contacts=w.bool("character_contacts", d.world.character_contacts),
    )
    w.check_unknown()

    f = root.table("floor")
    floor = FloorConfig(friction=f.float("friction", d.floor.friction, min=0.0, max=5.0))
    f.check_unknown()

    c = root.table("character")
    dc = d.character
    character = CharacterConfig(
        height=c.float("height", dc.height, min=0.2, max=5.0),
        mass=c.float("mass", dc.mass, min=0.0, min_exclusive=True),
        inertia=c.vector("inertia", 3, list(dc.inertia)),
        com_height=c.float("com_height", dc.com_height, min=0.0, min_exclusive=True),
        trunk_half_width=c.float("trunk_half_width", dc.trunk_half_width, min=0.01),
        trunk_half_depth=c.float("trunk_half_depth", dc.trunk_half_depth, min=0.01),
        trunk_bottom=c.float("trunk_bottom", dc.trunk_bottom, min=0.0),
        foot_radius=c.float("foot_radius", dc.foot_radius, min=0.005),
        foot_half_width=c.float("foot_half_width", dc.foot_half_width, min=0.0),
    )
    if any(i <= 0 for i in character.inertia):
        raise c.error("inertia", "every principal moment must be > 0")
    if character.com_height >= character.height:
        raise c.error("com_height", f"must be below the height ({character.height:g} m)")
    if character.trunk_bottom >= character.height:
        raise c.error("trunk_bottom", f"must be below the height ({character.height:g} m)")
    if 2 * character.foot_radius > character.com_height:
        raise c.error("foot_radius", "feet must fit below the centre of mass")
    c.check_unknown()

    k = root.table("controller")
    dk = d.controller
    controller = ControllerConfig(
        enabled=k.bool("enabled", dk.enabled),
        q_velocity=k.float("q_velocity", dk.q_velocity, min=0.0),
        q_tilt=k.float("q_tilt", dk.q_tilt, min=0.0),
        q_tilt_rate=k.float("q_tilt_rate", dk.q_tilt_rate, min=0.0),
        r_force=k.float("r_force", dk.r_force, min=0.0, min_exclusive=True),
        r_torque=k.float("r_torque", dk.r_torque, min=0.0, min_exclusive=True),
        max_leg_force=k.float("max_leg_force", dk.max_leg_force, min=0.0),
        min_leg_force=k.float("min_leg_force", dk.min_leg_force, min=0.0),
        cop_front=k.float("cop_front", dk.cop_front, min=0.0),
        cop_back=k.float("cop_back", dk.cop_back, min=0.0),
        cop_side=k.float("cop_side", dk.cop_side, min=0.0),
        yaw_kp=k.float("yaw_kp", dk.yaw_kp, min=0.0),
        yaw_kd=k.float("yaw_kd", dk.yaw_kd, min=0.0),
        yaw_torque_arm=k.float("yaw_torque_arm", dk.yaw_torque_arm, min=0.0),
        fall_tilt=_deg(k, "fall_tilt_deg", dk.fall_tilt, 1.0, 89.0),
        recover_tilt=_deg(k, "recover_tilt_deg", dk.recover_tilt, 0.1, 89.0),
        lying_tilt=_deg(k, "lying_tilt_deg", dk.lying_tilt, 1.0, 90.0),
        rest_speed=k.float("rest_speed", dk.rest_speed, min=0.0),
        rest_rate=k.float("rest_rate", dk.rest_rate, min=0.0),
        brake_kd=k.float("brake_kd", dk.brake_kd, min=0.0),
        brake_rot_kd=k.float("brake_rot_kd", dk.brake_rot_kd, min=0.0),
        lying_kp=k.float("lying_kp", dk.lying_kp, min=0.0),
        lying_kd=k.float("lying_kd", dk.lying_kd, min=0.0),
        stand_duration=k.float("stand_duration", dk.stand_duration, min=0.1),
        stand_kp=k.float("stand_kp", dk.stand_kp, min=0.0),
        stand_kd=k.float("stand_kd", dk.stand_kd, min=0.0),
        stand_position_kp=k.float("stand_position_kp", dk.stand_position_kp, min=0.0),
        stand_position_kd=k.float("stand_position_kd", dk.stand_position_kd, min=0.0),
        upright_tilt=_deg(k, "upright_tilt_deg", dk.upright_tilt, 0.1, 45.0),
    )
    if controller.min_leg_force > controller.max_leg_force:
        raise k.error("min_leg_force", "must not exceed max_leg_force")
    if controller.recover_tilt >= controller.fall_tilt:
        raise k.error("recover_tilt_deg", "must be below fall_tilt_deg")
    if controller.lying_tilt <= controller.fall_tilt:
        raise k.error("lying_tilt_deg", "must be above fall_tilt_deg")
    k.check_unknown()

    a = root.table("ai")
    da = d.ai
    ai = AIConfig(
        fallen_wait=a.float("fallen_wait", da.fallen_wait, min=0.0),
        give_up_side_tilt=_deg(a, "give_up_side_tilt_deg", da.give_up_side_tilt, 1.0, 90.0),
        give_up_slide_speed=a.float("give_up_slide_speed", da.give_up_slide_speed, min=0.0),
        give_up_slide_distance=a.float(
            "give_up_slide_distance", da.give_up_slide_distance, min=0.0
        ),
        walk_speed=a.float("walk_speed", da.walk_speed, min=0.0),
        walk_gain=a.float("walk_gain", da.walk_gain, min=0.0),
        arrive_radius=a.float("arrive_radius", da.arrive_radius, min=0.0),
    )
    a.check_unknown()

    i = root.table("impacts")
    di = d.impacts
    impacts = ImpactPresets(
        weak=i.float("weak", di.weak, min=0.0),
        strong=i.float("strong", di.strong, min=0.0),
        duration=i.float("duration", di.duration, min=0.0, min_exclusive=True),
    )
    i.check_unknown()

    objects = tuple(_object(s) for s in root.tables("objects"))
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise ConfigError(f"{root.origin}: [[objects]] names must be unique")
    root.check_unknown()
    return SimConfig(world, floor, character, controller, ai, impacts, objects, root.origin)


def _object(s: Section) -> ObjectConfig:
    shape = s.str("shape", choices=("box", "sphere"))
    size = s.vector("size", 3) if shape == "box" else s.vector("size", 1)
    if any(v <= 0 for v in size):
        raise s.error("size", "every dimension must be > 0")
    obj = ObjectConfig(
        name=s.str("name"),
        shape=shape,
        size=size,
        mass=s.float("mass", min=0.0, min_exclusive=True),
        position=s.vector("position", 3),
        friction=s.float("friction", 0.8, min=0.0),
    )
    s.check_unknown()
    return obj


def _deg(s: Section, key: str, default_rad: float, lo: float, hi: float) -> float:
    return math.radians(s.float(key, math.degrees(default_rad), min=lo, max=hi))

