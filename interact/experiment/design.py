"""The experiment's design (paper §6.2, Figure 9): the condition grid, the four parameters a
viewer estimates, the nuisance model that makes trials of one condition differ, and the seeds.

A *condition* is one cell of Figure 9's grid. A *trial* is a condition plus one draw of the
nuisance model (push instant, heading, position, small jitters of |F|, angles and height);
it is drawn from a generator seeded by (seed, condition number), so a trial does not depend
on which batch or worker runs it. Training and test trials use disjoint seed ranges.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from common.configfile import load_toml, resolve_config
from common.errors import UserError
from common.impacts import NAMES as FORCES
from common.impacts import ImpactPresets
from common.settings import read_settings, setting

POS_DEG = (-45.0, 0.0, 45.0)
DIR_DEG = (-45.0, 0.0, 45.0)
H_M = (0.0, 0.5, 1.0)
DEFAULT_PROTOCOL = "experiment.toml"


@dataclass(frozen=True)
class Condition:
    """One cell of Figure 9: θpos, θdir (degrees), h (m) and the |F| preset."""

    pos: float
    dir: float
    h: float
    force: str

    @property
    def label(self) -> str:
        return f"pos={self.pos:+.0f} dir={self.dir:+.0f} h={self.h:.1f} {self.force}"

    def value(self, parameter: str) -> float:
        """The condition's value of one estimated parameter (see PARAMETERS)."""
        return PARAMETER_VALUE[parameter](self)


def figure9_grid() -> tuple[Condition, ...]:
    """The 54 conditions, θpos slowest and |F| fastest."""
    return tuple(Condition(p, d, h, f) for p, d, h, f in itertools.product(POS_DEG, DIR_DEG,
                                                                           H_M, FORCES))


@dataclass(frozen=True)
class Parameter:
    """An estimated parameter: its choices and the minimum interval between them (§6.3
    normalises distances by it)."""

    key: str
    title: str
    choices: tuple[float, ...]

    @property
    def interval(self) -> float:
        return float(np.min(np.diff(self.choices)))

    def names(self) -> list[str]:
        if self.key == "force":
            return list(FORCES)
        unit = " m" if self.key == "h" else "°"
        return [f"{c:+g}{unit}" if unit == "°" else f"{c:g}{unit}" for c in self.choices]


# §6.3: θpos, the absolute direction θdir + θpos (not θdir itself), h and |F| (weak 0,
# strong 1), in this order everywhere (tables, JSON, CSV).
PARAMETERS = (
    Parameter("pos", "θpos", POS_DEG),
    Parameter("dir_plus_pos", "θdir+θpos", (-90.0, -45.0, 0.0, 45.0, 90.0)),
    Parameter("h", "h", H_M),
    Parameter("force", "|F|", (0.0, 1.0)),
)
PARAMETER_KEYS = tuple(p.key for p in PARAMETERS)
PARAMETER_VALUE = {
    "pos": lambda c: c.pos,
    "dir_plus_pos": lambda c: c.pos + c.dir,
    "h": lambda c: c.h,
    "force": lambda c: float(FORCES.index(c.force)),
}
# The paper's human figures (Table 1: 6 subjects x 20 trials).
PAPER_TABLE1 = {
    "accuracy": {"pos": 0.73, "dir_plus_pos": 0.78, "h": 0.54, "force": 0.88},
    "mu": {"pos": 0.017, "dir_plus_pos": -0.099, "h": -0.008, "force": 0.041},
    "sigma": {"pos": 0.545, "dir_plus_pos": 0.488, "h": 0.766, "force": 0.350},
}


def parameter(key: str) -> Parameter:
    return PARAMETERS[PARAMETER_KEYS.index(key)]


def select_conditions(spec: str | None) -> tuple[Condition, ...]:
    """The grid, or the part of it matching ``pos=0,h=1.0,force=strong`` (any subset of the
    keys pos, dir, h, force)."""
    grid = figure9_grid()
    if not spec:
        return grid
    want: dict[str, str] = {}
    for item in spec.split(","):
        key, sep, value = item.strip().partition("=")
        if not sep or key not in ("pos", "dir", "h", "force"):
            raise UserError(f"--conditions {spec!r}: {item.strip()!r} is not one of "
                            "pos=, dir=, h=, force=")
        want[key] = value.strip()
    out = []
    for c in grid:
        ok = True
        for key, value in want.items():
            if key == "force":
                ok &= c.force == value
            else:
                try:
                    ok &= math.isclose(getattr(c, key), float(value), abs_tol=1e-9)
                except ValueError:
                    raise UserError(f"--conditions {spec!r}: {key}={value!r} is not a "
                                    "number") from None
        if ok:
            out.append(c)
    if not out:
        raise UserError(f"--conditions {spec!r}: no Figure 9 condition matches (pos and dir "
                        "are -45, 0, 45; h 0, 0.5, 1; force weak, strong)")
    return tuple(out)


@dataclass(frozen=True)
class TrialSettings:
    """``[trials]``: how a trial is watched."""

    window: float = setting(8.0, min=0.5, max=60.0, unit="s",
                            doc="watched after the push at most")
    rest_hold: float = setting(1.0, min=0.0, unit="s",
                               doc="a trial ends once its character has been at rest this long")
    fps: float = setting(30.0, min=5.0, max=240.0, unit="1/s",
                         doc="frames per second of what the viewer (and the observer) sees")
    spacing: float = setting(6.0, min=3.0, unit="m",
                             doc="between the characters of one world; they never collide")

    def check(self, sec) -> None:
        if self.rest_hold > self.window:
            raise sec.error("rest_hold", f"must not exceed window ({self.window:g} s)")


@dataclass(frozen=True)
class NuisanceSettings:
    """``[nuisance]``: what varies between trials of one condition (uniform within +-)."""

    push_time: tuple[float, float] = setting((0.6, 1.6), unit="s",
                                             doc="the push starts at a uniform instant here")
    heading_deg: float = setting(180.0, min=0.0, max=180.0, unit="deg",
                                 doc="the character faces a uniform heading within +- this")
    position: float = setting(0.5, min=0.0, unit="m",
                              doc="the start position moves within +- this in x and in z")
    force_jitter: float = setting(0.10, min=0.0, max=0.9,
                                  doc="|F| is the preset times a uniform factor in 1 +- this")
    angle_jitter_deg: float = setting(5.0, min=0.0, max=22.0, unit="deg",
                                      doc="theta_pos and theta_dir each move within +- this")
    height_jitter: float = setting(0.05, min=0.0, max=0.24, unit="m",
                                   doc="h moves within +- this, clipped to the body")

    def check(self, sec) -> None:
        lo, hi = self.push_time
        if not 0.2 <= lo <= hi:
            raise sec.error("push_time", "must be [earliest, latest] with "
                                         "0.2 <= earliest <= latest")


@dataclass(frozen=True)
class Protocol:
    """How trials are run and what varies between them (configs/experiment.toml)."""

    trials: TrialSettings = field(default_factory=TrialSettings)
    nuisance: NuisanceSettings = field(default_factory=NuisanceSettings)
    source: str = "(built-in defaults)"


def load_protocol(path: str | Path | None = None) -> Protocol:
    """Read and check an experiment file; ``None`` means configs/experiment.toml."""
    p = resolve_config(path, DEFAULT_PROTOCOL)
    root = load_toml(p)
    trials = read_settings(TrialSettings, root.table("trials"))
    sec = root.table("nuisance")
    nuisance = read_settings(NuisanceSettings, sec)
    root.check_unknown()
    if nuisance.position > trials.spacing / 4:
        raise sec.error("position", f"must be at most a quarter of [trials] spacing "
                                    f"({trials.spacing:g} m) so characters stay apart")
    return Protocol(trials, nuisance, str(p))


@dataclass(frozen=True)
class TrialSpec:
    """One trial: its condition and what the nuisance model drew for it (the values that
    were actually applied)."""

    seed: int
    index: int  # condition number in the grid
    condition: Condition
    push_time: float  # s
    heading: float  # θy at the start, radians
    offset: tuple[float, float]  # m, x and z from the character's grid slot
    force: float  # N
    pos: float  # deg
    dir: float  # deg
    h: float  # m


def draw_trial(proto: Protocol, seed: int, index: int, condition: Condition,
               presets: ImpactPresets, height: float) -> TrialSpec:
    """The trial of ``condition`` (number ``index`` of the grid) under ``seed``."""
    n = proto.nuisance
    u = np.random.default_rng([seed, index]).uniform(-1.0, 1.0, size=8)
    lo, hi = n.push_time
    return TrialSpec(
        seed=seed, index=index, condition=condition,
        push_time=lo + (hi - lo) * (u[0] + 1.0) / 2.0,
        heading=math.radians(n.heading_deg * u[1]),
        offset=(n.position * u[2], n.position * u[3]),
        force=presets.magnitude(condition.force) * (1.0 + n.force_jitter * u[4]),
        pos=condition.pos + n.angle_jitter_deg * u[5],
        dir=condition.dir + n.angle_jitter_deg * u[6],
        h=min(max(condition.h + n.height_jitter * u[7], 0.0), height),
    )


def split_seeds(first: int, per_split: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Training seeds first .. first+n-1 and test seeds the next n: disjoint by construction."""
    if per_split < 1:
        raise UserError(f"--trials {per_split}: must be at least 1")
    if first < 0:
        raise UserError(f"--seed {first}: must be >= 0")
    train = tuple(range(first, first + per_split))
    return train, tuple(range(first + per_split, first + 2 * per_split))
