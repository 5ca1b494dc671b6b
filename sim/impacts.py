"""Impacts as in the paper's Figure 9 / §6.2, and where they land on the body.

An impact is a force of magnitude |F| held for a duration at a point of the body surface at
height h above the floor (the soles, for an upright body), at azimuth θpos around the vertical
axis measured from the character's front, pointing along the horizontal inward radial there
(toward the vertical axis) turned by θdir about the vertical. Both angles are counter-clockwise
seen from above, i.e. positive toward the character's left; the absolute direction is
θpos + θdir, as the paper's Table 1 scores it. θpos = 0, θdir = 0 pushes the chest straight
back; every impact pushes horizontally, as in Figure 9.

The surface is the §6.1 rigid body's: the trunk ellipsoid above ``trunk_bottom`` and the feet
capsule below it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.errors import UserError
from common.impacts import NAMES as PRESET_NAMES
from sim.config import CharacterConfig, SimConfig


@dataclass(frozen=True)
class Impact:
    at: float  # s, simulated time the force starts
    force: float  # N, magnitude
    duration: float  # s
    h: float  # m above the soles
    pos_deg: float  # azimuth of the point, from the front, counter-clockwise from above
    dir_deg: float  # turn of the force from the inward radial, counter-clockwise
    id: int = 0  # which character


_KEYS = ("at", "force", "duration", "h", "pos", "dir", "id")


def parse_impact(spec: str, cfg: SimConfig, n_characters: int) -> Impact:
    """Parse ``at=1,force=strong,h=1.0,pos=0,dir=45`` (the CLI's --impact SPEC).

    ``force`` takes newtons or a preset name from the config's [impacts] table.
    """
    values: dict[str, str] = {}
    for item in spec.split(","):
        item = item.strip()
        if not item:
            continue
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not value.strip():
            raise UserError(f"--impact {spec!r}: {item!r} is not key=value")
        if key not in _KEYS:
            raise UserError(f"--impact {spec!r}: unknown key {key!r} (keys: {', '.join(_KEYS)})")
        if key in values:
            raise UserError(f"--impact {spec!r}: {key!r} given twice")
        values[key] = value.strip()
    for required in ("at", "force", "h"):
        if required not in values:
            raise UserError(f"--impact {spec!r}: missing {required}=")

    def number(key: str, default: float | None = None) -> float:
        if key not in values:
            assert default is not None
            return default
        try:
            x = float(values[key])
        except ValueError:
            raise UserError(f"--impact {spec!r}: {key}={values[key]!r} is not a number") from None
        if not math.isfinite(x):
            raise UserError(f"--impact {spec!r}: {key}={values[key]!r} is not finite")
        return x

    force = cfg.impacts.magnitude(values["force"]) if values["force"] in PRESET_NAMES \
        else number("force")
    impact = Impact(
        at=number("at"),
        force=force,
        duration=number("duration", cfg.impacts.duration),
        h=number("h"),
        pos_deg=number("pos", 0.0),
        dir_deg=number("dir", 0.0),
        id=int(number("id", 0.0)),
    )
    problem = impact_problem(impact, cfg.character, n_characters)
    if problem:
        raise UserError(f"--impact {spec!r}: {problem}")
    return impact


def impact_problem(impact: Impact, ch: CharacterConfig, n_characters: int) -> str | None:
    """Why an impact cannot be applied, or None."""
    if impact.at < 0:
        return f"at={impact.at:g} is negative"
    if impact.duration <= 0:
        return f"duration={impact.duration:g} must be > 0"
    if impact.force < 0:
        return f"force={impact.force:g} must be >= 0"
    if not 0.0 <= impact.h <= ch.height:
        return f"h={impact.h:g} is outside the body (0 to {ch.height:g} m above the floor)"
    if impact.id != int(impact.id) or not 0 <= impact.id < n_characters:
        return f"id={impact.id} is not a character (0 to {n_characters - 1})"
    return None


def surface_point(ch: CharacterConfig, h: float, pos_rad: float) -> np.ndarray:
    """The body-surface point at height h and azimuth pos in S_r (origin at the centre of
    mass, x left, y up, z front).

    The outline at h is the body's horizontal cross-section seen from above: the trunk
    ellipsoid's ellipse and, up to the top of the feet, the feet capsule's stadium (its
    silhouette, so at h = 0 the soles' outline), whichever reaches farther along the azimuth.
    So the point is off the vertical axis at every h and θpos always moves it; only at the
    trunk's very top, where the ellipsoid closes, it is taken on the section 1 % of the half
    height below.
    """
    sin_p, cos_p = math.sin(pos_rad), math.cos(pos_rad)
    rho = 0.0
    if h >= ch.trunk_bottom:
        y = min(abs(h - ch.trunk_center) / ch.trunk_half_height, 0.99)
        shrink = math.sqrt(1.0 - y * y)
        a, c = ch.trunk_half_width * shrink, ch.trunk_half_depth * shrink
        rho = 1.0 / math.sqrt((sin_p / a) ** 2 + (cos_p / c) ** 2)
    if h <= 2.0 * ch.foot_radius:
        rho = max(rho, _stadium_ray(ch.foot_half_width, ch.foot_radius, sin_p, cos_p))
    return np.array([rho * sin_p, h - ch.com_height, rho * cos_p])


def _stadium_ray(half_len: float, w: float, sin_p: float, cos_p: float) -> float:
    """Distance along (sin_p, cos_p) in the x–z plane from the centre to the outline of a
    stadium |x| ≤ L, |z| ≤ w with rounded ends of radius w."""
    # Flat faces z = ±w.
    if abs(cos_p) > 1e-12:
        t = w / abs(cos_p)
        if abs(t * sin_p) <= half_len:
            return t
    # Rounded end centred at x = ±L: solve |t d − c| = w.
    cx = math.copysign(half_len, sin_p)
    b = cx * sin_p
    return b + math.sqrt(max(0.0, b * b - (cx * cx - w * w)))


def impact_geometry(ch: CharacterConfig, impact: Impact) -> tuple[np.ndarray, np.ndarray]:
    """The impact's application point in S_r and its force vector in S_c (N): the inward
    radial turned by θdir, i.e. along azimuth θpos + θdir + 180°."""
    point = surface_point(ch, impact.h, math.radians(impact.pos_deg))
    a = math.radians(impact.pos_deg + impact.dir_deg)
    return point, -impact.force * np.array([math.sin(a), 0.0, math.cos(a)])
