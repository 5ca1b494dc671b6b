"""Impacts as in the paper's Figure 9 / §6.2, and where they land on the body.

An impact is a force of magnitude |F| held for a duration at a point of the body surface at
height h above the floor (the soles, for an upright body), at azimuth θpos around the vertical
axis measured from the character's front, pointing along the inward surface normal there
turned by θdir about the vertical. Both angles are counter-clockwise seen from above, i.e.
positive toward the character's left; the absolute direction is θpos + θdir. θpos = 0,
θdir = 0 pushes the chest straight back. The normal is the horizontal one of the body's
cross-section at h, so every impact pushes horizontally, as in Figure 9.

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
    dir_deg: float  # turn of the force from the inward normal, counter-clockwise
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


def surface_point(ch: CharacterConfig, h: float, pos_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """The body-surface point at height h and azimuth pos, and the inward horizontal normal
    there, both in S_r (origin at the centre of mass, x left, y up, z front)."""
    sin_p, cos_p = math.sin(pos_rad), math.cos(pos_rad)
    if h >= ch.trunk_bottom:
        # Trunk ellipsoid cross-section: semi-axes (A, C) scaled by the height.
        y = (h - ch.trunk_center) / ch.trunk_half_height
        shrink = math.sqrt(max(0.0, 1.0 - y * y))
        a, c = ch.trunk_half_width * shrink, ch.trunk_half_depth * shrink
        if shrink < 1e-9:
            rho, normal = 0.0, np.array([-sin_p, 0.0, -cos_p])
        else:
            rho = 1.0 / math.sqrt((sin_p / a) ** 2 + (cos_p / c) ** 2)
            x, z = rho * sin_p, rho * cos_p
            normal = -np.array([x / (a * a), 0.0, z / (c * c)])
    else:
        # Feet capsule cross-section: a stadium, half-depth w, straight half-length L in x.
        r, half_len = ch.foot_radius, ch.foot_half_width
        w = math.sqrt(max(0.0, r * r - (h - r) ** 2))
        rho, normal = _stadium_ray(half_len, w, sin_p, cos_p)
    point = np.array([rho * sin_p, h - ch.com_height, rho * cos_p])
    norm = np.linalg.norm(normal)
    return point, normal / norm if norm > 0 else np.array([-sin_p, 0.0, -cos_p])


def _stadium_ray(
    half_len: float, w: float, sin_p: float, cos_p: float
) -> tuple[float, np.ndarray]:
    """Distance along (sin_p, cos_p) in the x–z plane to a stadium |x| ≤ L (rounded ends of
    radius w), and the inward normal there."""
    if w <= 0.0:
        return 0.0, np.array([-sin_p, 0.0, -cos_p])
    # Flat faces z = ±w.
    if abs(cos_p) > 1e-12:
        t = w / abs(cos_p)
        if abs(t * sin_p) <= half_len:
            return t, np.array([0.0, 0.0, -math.copysign(1.0, cos_p)])
    # Rounded end centred at x = ±L: solve |t d − c| = w.
    cx = math.copysign(half_len, sin_p)
    b = cx * sin_p
    t = b + math.sqrt(max(0.0, b * b - (cx * cx - w * w)))
    px, pz = t * sin_p - cx, t * cos_p
    return t, -np.array([px, 0.0, pz])


def impact_geometry(ch: CharacterConfig, impact: Impact) -> tuple[np.ndarray, np.ndarray]:
    """The impact's application point in S_r and its force vector in S_c (N)."""
    point, normal = surface_point(ch, impact.h, math.radians(impact.pos_deg))
    d = math.radians(impact.dir_deg)
    c, s = math.cos(d), math.sin(d)
    # Turn counter-clockwise seen from above (about +y): (x, z) -> (x c + z s, −x s + z c).
    direction = np.array([normal[0] * c + normal[2] * s, 0.0, -normal[0] * s + normal[2] * c])
    return point, impact.force * direction
