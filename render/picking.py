"""Ray casting against the drawn capsules: which body part, and where, is under the mouse.

Each capsule-mesh instance is ``R @ ((unit * r + side * h * y) * scale) + c`` (render.scene),
so mapping the ray into the instance's frame and dividing by ``scale`` turns it into a ray
against a plain capsule of radius r and half-length h along y. The map is linear, so the ray
parameter t of a hit is the same in both spaces: the nearest t over all instances is the hit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from render.scene import Scene


@dataclass(frozen=True)
class Hit:
    """The nearest body part under a ray: ``character`` and ``part`` index (the scene's
    owners), the world point, and the ray distance ``t``."""

    character: int
    part: int
    point: np.ndarray
    t: float


def _sphere_t(o: np.ndarray, d: np.ndarray, center_y: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Nearest non-negative t of rays (K,3) against spheres at (0, center_y, 0); inf if none."""
    oc = o.copy()
    oc[:, 1] -= center_y
    a = np.einsum("ij,ij->i", d, d)
    b = np.einsum("ij,ij->i", oc, d)
    c = np.einsum("ij,ij->i", oc, oc) - r * r
    disc = b * b - a * c
    ok = disc >= 0
    sq = np.sqrt(np.where(ok, disc, 0.0))
    t0 = (-b - sq) / a
    t1 = (-b + sq) / a
    t = np.where(t0 >= 0, t0, t1)  # a ray starting inside a sphere hits its far side
    return np.where(ok & (t >= 0), t, np.inf)


def ray_capsules(origin: np.ndarray, direction: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Ray distance t to each capsule-mesh instance in ``rows`` (K,21); inf where missed."""
    k = len(rows)
    if k == 0:
        return np.zeros(0)
    rot = rows[:, 0:9].reshape(k, 3, 3)  # rows of this array are the rotation's columns
    center, scale = rows[:, 9:12], rows[:, 12:15]
    r, h = rows[:, 15], rows[:, 16]
    o = np.einsum("kab,kb->ka", rot, origin - center) / scale
    d = np.einsum("kab,b->ka", rot, direction) / scale
    # the cylinder |(x, z)| = r for |y| <= h
    a = d[:, 0] ** 2 + d[:, 2] ** 2
    b = o[:, 0] * d[:, 0] + o[:, 2] * d[:, 2]
    c = o[:, 0] ** 2 + o[:, 2] ** 2 - r * r
    disc = b * b - a * c
    ok = (disc >= 0) & (a > 1e-15)
    sq = np.sqrt(np.where(ok, disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (-b - sq) / a
        t1 = (-b + sq) / a
    t_cyl = np.where(t0 >= 0, t0, t1)
    y = o[:, 1] + t_cyl * d[:, 1]
    t_cyl = np.where(ok & (t_cyl >= 0) & (np.abs(y) <= h), t_cyl, np.inf)
    t_caps = np.minimum(_sphere_t(o, d, h, r), _sphere_t(o, d, -h, r))
    return np.minimum(t_cyl, t_caps)


def pick(scene: Scene, origin: np.ndarray, direction: np.ndarray) -> Hit | None:
    """The nearest character body part hit by the ray, or None (scenery is ignored)."""
    body = scene.owners[:, 0] >= 0
    if not body.any():
        return None
    idx = np.flatnonzero(body)
    t = ray_capsules(np.asarray(origin, float), np.asarray(direction, float),
                     scene.capsules[idx].astype(float))
    k = int(np.argmin(t))
    if not np.isfinite(t[k]):
        return None
    row = idx[k]
    point = np.asarray(origin, float) + t[k] * np.asarray(direction, float)
    return Hit(int(scene.owners[row, 0]), int(scene.owners[row, 1]), point, float(t[k]))
