"""The simulation's configuration: typed, validated views of a TOML file like configs/paper.toml.

Every number the physics, controller and AI use is declared here once, as a setting (default,
range, unit; common/settings.py reads them), so an experiment is one file. configs/paper.toml
lists every setting with its default and says what it means (a test holds the two equal).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

from common.configfile import Section, load_toml, resolve_config
from common.errors import ConfigError
from common.impacts import ImpactPresets
from common.settings import read_settings, setting

DEFAULT_CONFIG = "paper.toml"


@dataclass(frozen=True)
class WorldConfig:
    dt: float = setting(0.001, min=1e-5, max=0.02, unit="s",
                        doc="physics and control step: the 1 kHz loop")
    gravity: float = setting(9.81, min=0.0, max=100.0, unit="m/s^2", doc="along -y")
    spacing: float = setting(2.0, min=0.1, unit="m",
                             doc="characters stand on a grid this far apart")
    floor: bool = setting(True, doc="a floor plane at y = 0")
    character_contacts: bool = setting(True, doc="characters collide with each other")


@dataclass(frozen=True)
class FloorConfig:
    friction: float = setting(0.8, min=0.0, max=5.0,
                              doc="Coulomb friction: limits the controller's |f_F| <= mu f_N")


@dataclass(frozen=True)
class CharacterConfig:
    height: float = setting(1.5, min=0.2, max=5.0, unit="m")
    mass: float = setting(40.0, min=0.0, min_exclusive=True, unit="kg")
    inertia: tuple[float, float, float] = setting((10.0, 10.0, 10.0), unit="kg m^2",
                                                  doc="principal moments")
    com_height: float = setting(0.8, min=0.0, min_exclusive=True, unit="m",
                                doc="centre of mass above the soles when upright")
    trunk_half_width: float = setting(0.24, min=0.01, unit="m", doc="sideways semi-axis")
    trunk_half_depth: float = setting(0.15, min=0.01, unit="m", doc="front-back semi-axis")
    trunk_bottom: float = setting(0.1, min=0.0, unit="m",
                                  doc="the trunk's lowest point above the soles")
    foot_radius: float = setting(0.05, min=0.005, unit="m")
    foot_half_width: float = setting(0.12, min=0.0, unit="m",
                                     doc="half-length of the feet capsule, across the body")

    @property
    def trunk_half_height(self) -> float:
        return (self.height - self.trunk_bottom) / 2

    @property
    def trunk_center(self) -> float:
        """Height of the trunk ellipsoid's centre above the soles."""
        return self.trunk_bottom + self.trunk_half_height

    def check(self, sec: Section) -> None:
        if any(i <= 0 for i in self.inertia):
            raise sec.error("inertia", "every principal moment must be > 0")
        a, b, c = sorted(self.inertia)
        if a + b < c:  # no rigid body has such moments; MuJoCo refuses the model
            raise sec.error("inertia", "no rigid body has these moments: the two smaller must "
                            "add up to at least the largest")
        if self.com_height >= self.height:
            raise sec.error("com_height", f"must be below the height ({self.height:g} m)")
        if self.trunk_bottom >= self.height:
            raise sec.error("trunk_bottom", f"must be below the height ({self.height:g} m)")
        if 2 * self.foot_radius > self.com_height:
            raise sec.error("foot_radius", "feet must fit below the centre of mass")


@dataclass(frozen=True)
class ControllerConfig:
    enabled: bool = setting(True)
    # upright: capture-point stepping on the linear inverted pendulum (sim/controller.py)
    trunk_kp: float = setting(25.0, min=0.0, unit="1/s^2",
                              doc="the lean's PD path back to upright: stiffness")
    trunk_kd: float = setting(8.0, min=0.0, unit="1/s", doc="and damping")
    max_leg_force: float = setting(220.0, min=0.0, unit="N", doc="cap on |f_F|")
    min_leg_force: float = setting(0.0, min=0.0, unit="N", doc="softer commands are dropped")
    cop_front: float = setting(0.10, min=0.001, unit="m",
                               doc="the stance foot's CoP ellipse: toes")
    cop_back: float = setting(0.06, min=0.001, unit="m", doc="heels")
    cop_side: float = setting(0.12, min=0.001, unit="m", doc="either side")
    step_front: float = setting(0.40, min=0.001, unit="m",
                                doc="a step's reach from under the centre of mass: ahead")
    step_back: float = setting(0.25, min=0.001, unit="m", doc="behind")
    step_side: float = setting(0.20, min=0.001, unit="m", doc="to either side")
    step_time: float = setting(0.25, min=0.0, min_exclusive=True, max=5.0, unit="s",
                               doc="a step's swing")
    yaw_kd: float = setting(200.0, min=0.0, unit="N m s/rad",
                            doc="torsional friction's slope before it slips")
    yaw_torque_arm: float = setting(0.012, min=0.0, unit="m",
                                    doc="|tau_y| <= mu f_N arm (a single foot's pivot)")
    heading_gain: float = setting(1.0, min=0.0, unit="1/s",
                                  doc="turn rate per radian toward an AI goal heading")
    turn_rate: float = setting(math.radians(45.0), degrees=True, min=0.0, max=3600.0,
                               unit="deg/s", doc="the fastest such turn")
    fall_tilt: float = setting(math.radians(22.0), degrees=True, min=1.0, max=89.0,
                               doc="upright -> falling beyond this tilt")
    recover_tilt: float = setting(math.radians(6.0), degrees=True, min=0.1, max=89.0,
                                  doc="falling -> upright back under this, slow")
    lying_tilt: float = setting(math.radians(55.0), degrees=True, min=1.0, max=90.0,
                                doc="falling -> fallen needs this tilt, and rest")
    rest_speed: float = setting(0.08, min=0.0, unit="m/s", doc="at rest below this speed")
    rest_rate: float = setting(0.4, min=0.0, unit="rad/s", doc="and this turn rate")
    brake_kd: float = setting(120.0, min=0.0, doc="braking the horizontal velocity when down")
    brake_rot_kd: float = setting(4.0, min=0.0, doc="braking the spin when down")
    lying_kd: float = setting(40.0, min=0.0, unit="N m s/rad",
                              doc="braking the spin once lying")
    stand_duration: float = setting(2.5, min=0.1, unit="s", doc="the standing-up path")
    stand_kp: float = setting(600.0, min=0.0, doc="standing up: orientation PD")
    stand_kd: float = setting(120.0, min=0.0)
    stand_position_kp: float = setting(800.0, min=0.0, doc="standing up: height PD")
    stand_position_kd: float = setting(300.0, min=0.0)
    upright_tilt: float = setting(math.radians(4.0), degrees=True, min=0.1, max=45.0,
                                  doc="standing_up -> upright under this at the path's end")

    def check(self, sec: Section) -> None:
        if self.min_leg_force > self.max_leg_force:
            raise sec.error("min_leg_force", "must not exceed max_leg_force")
        for axis in ("front", "back", "side"):
            if getattr(self, f"step_{axis}") < getattr(self, f"cop_{axis}"):
                raise sec.error(f"step_{axis}", f"a step must reach at least cop_{axis}")
        if self.recover_tilt >= self.fall_tilt:
            raise sec.error("recover_tilt_deg", "must be below fall_tilt_deg")
        if self.lying_tilt <= self.fall_tilt:
            raise sec.error("lying_tilt_deg", "must be above fall_tilt_deg")


@dataclass(frozen=True)
class AIConfig:
    fallen_wait: float = setting(1.0, min=0.0, unit="s",
                                 doc="lying still this long before standing up")
    give_up_side_tilt: float = setting(math.radians(35.0), degrees=True, min=1.0, max=90.0,
                                       doc="fallen sideways beyond this: do not stand up")
    give_up_slide_speed: float = setting(0.15, min=0.0, unit="m/s",
                                         doc="moving faster: do not start standing up")
    give_up_slide_distance: float = setting(0.25, min=0.0, unit="m",
                                            doc="feet pushed this far while standing: give up")
    walk_speed: float = setting(0.8, min=0.0, unit="m/s", doc="toward a goal position")
    walk_gain: float = setting(1.0, min=0.0, unit="1/s",
                               doc="target velocity = gain * distance, capped")
    arrive_radius: float = setting(0.05, min=0.0, unit="m")


OBJECT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
"""What an ``[[objects]]`` name may be: it names a body in the world and in recordings."""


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


TABLES = {"world": WorldConfig, "floor": FloorConfig, "character": CharacterConfig,
          "controller": ControllerConfig, "ai": AIConfig, "impacts": ImpactPresets}
"""Each table of a simulation config and the settings it holds."""


# Settings of earlier versions: the LQR controller's weights and its heading spring and lying
# pull, gone with the capture-point controller (issue 17).
RETIRED = {"controller": ("q_velocity", "q_tilt", "q_tilt_rate", "r_force", "r_torque",
                          "yaw_kp", "lying_kp")}


def config_from_section(root: Section, *, recorded: bool = False) -> SimConfig:
    """Build a SimConfig from a parsed TOML root; missing keys take the declared defaults
    (those of configs/paper.toml). A retired setting is refused with a line saying so, except
    in the config a recording embeds (``recorded``), where it is skipped: an old recording
    replays on today's physics."""
    sections = {name: root.table(name) for name in TABLES}
    for name, keys in RETIRED.items():
        for key in keys:
            if sections[name].has(key):
                if not recorded:
                    raise sections[name].error(key, "retired with the LQR controller: "
                                                    "remove it (configs/paper.toml lists "
                                                    "today's settings)")
                sections[name].float(key)
    tables = {name: read_settings(cls, sections[name]) for name, cls in TABLES.items()}
    objects = tuple(_object(s) for s in root.tables("objects"))
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise ConfigError(f"{root.origin}: [[objects]] names must be unique")
    root.check_unknown()
    return SimConfig(**tables, objects=objects, source=root.origin)


def _object(s: Section) -> ObjectConfig:
    shape = s.str("shape", choices=("box", "sphere"))
    size = s.vector("size", 3) if shape == "box" else s.vector("size", 1)
    if any(v <= 0 for v in size):
        raise s.error("size", "every dimension must be > 0")
    name = s.str("name")
    if not OBJECT_NAME.fullmatch(name):
        raise s.error("name", "must be 1 to 64 letters, digits or _ (not starting with a digit)")
    obj = ObjectConfig(
        name=name,
        shape=shape,
        size=size,
        mass=s.float("mass", min=0.0, min_exclusive=True),
        position=s.vector("position", 3),
        friction=s.float("friction", 0.8, min=0.0),
    )
    s.check_unknown()
    return obj

