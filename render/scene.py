"""What one frame shows, as plain numpy arrays: the renderer draws it, the picker ray-casts it.

A shape instance is one row of 21 float32: the three columns of its rotation (world from
local), its position, a per-axis scale, ``params`` (radius, half-length — see
:mod:`render.meshes`) and an sRGB colour with alpha. Three instanced draws cover everything:
the capsule mesh (capsules, spheres, ellipsoids), the box mesh and the arrow mesh. Builders
here are vectorised over any number of instances, so 1,000 characters cost a few numpy calls.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from render.meshes import ARROW_HEAD_LENGTH

INSTANCE_FLOATS = 21
_ROT, _POS, _SCALE, _PARAMS, _COLOR = slice(0, 9), slice(9, 12), slice(12, 15), slice(15, 17), \
    slice(17, 21)


def _colors(color: np.ndarray | tuple, k: int) -> np.ndarray:
    c = np.asarray(color, np.float32)
    if c.shape[-1] == 3:
        c = np.concatenate([c, np.ones(c.shape[:-1] + (1,), np.float32)], axis=-1)
    return np.broadcast_to(c, (k, 4))


def instances(rot: np.ndarray, pos: np.ndarray, scale: np.ndarray, params: np.ndarray,
              color: np.ndarray | tuple) -> np.ndarray:
    """Pack (K,3,3) rotations, (K,3) positions, (K,3) scales, (K,2) params, colours."""
    pos = np.asarray(pos, np.float32).reshape(-1, 3)
    k = len(pos)
    out = np.empty((k, INSTANCE_FLOATS), np.float32)
    out[:, _ROT] = np.swapaxes(np.broadcast_to(rot, (k, 3, 3)), 1, 2).reshape(k, 9)
    out[:, _POS] = pos
    out[:, _SCALE] = np.broadcast_to(scale, (k, 3))
    out[:, _PARAMS] = np.broadcast_to(params, (k, 2))
    out[:, _COLOR] = _colors(color, k)
    return out


def basis_from_y(direction: np.ndarray) -> np.ndarray:
    """Rotations (K,3,3) whose local y axis points along each (K,3) direction."""
    d = np.asarray(direction, float).reshape(-1, 3)
    n = np.linalg.norm(d, axis=1, keepdims=True)
    y = np.where(n > 1e-12, d / np.maximum(n, 1e-12), [0.0, 1.0, 0.0])
    helper = np.where(np.abs(y[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    z = np.cross(helper, y)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


def capsules(a: np.ndarray, b: np.ndarray, radius: np.ndarray | float,
             color: np.ndarray | tuple) -> np.ndarray:
    """Capsules between endpoint pairs a, b (K,3)."""
    a = np.asarray(a, float).reshape(-1, 3)
    b = np.asarray(b, float).reshape(-1, 3)
    k = len(a)
    half = np.linalg.norm(b - a, axis=1) / 2
    params = np.stack([np.broadcast_to(radius, (k,)), half], axis=1)
    return instances(basis_from_y(b - a), (a + b) / 2, np.ones(3), params, color)


def spheres(center: np.ndarray, radius: np.ndarray | float, color: np.ndarray | tuple
            ) -> np.ndarray:
    c = np.asarray(center, float).reshape(-1, 3)
    params = np.stack([np.broadcast_to(radius, (len(c),)), np.zeros(len(c))], axis=1)
    return instances(np.eye(3), c, np.ones(3), params, color)


def ellipsoids(center: np.ndarray, rot: np.ndarray, semi_axes: np.ndarray,
               color: np.ndarray | tuple) -> np.ndarray:
    return instances(rot, center, semi_axes, np.array([1.0, 0.0]), color)


def boxes(center: np.ndarray, rot: np.ndarray, half_extents: np.ndarray,
          color: np.ndarray | tuple) -> np.ndarray:
    return instances(rot, center, half_extents, np.array([1.0, 0.0]), color)


def arrows(tip: np.ndarray, vector: np.ndarray, radius: float | np.ndarray,
           color: np.ndarray | tuple) -> np.ndarray:
    """Arrows ending at ``tip`` with the length and direction of ``vector`` (K,3); a vector
    shorter than the head is drawn as the head alone."""
    tip = np.asarray(tip, float).reshape(-1, 3)
    v = np.asarray(vector, float).reshape(-1, 3)
    length = np.linalg.norm(v, axis=1)
    r = np.broadcast_to(np.asarray(radius, float), length.shape)
    shaft = np.maximum(length - ARROW_HEAD_LENGTH * r, 0.0)
    tail = tip - v / np.maximum(length, 1e-12)[:, None] * (shaft + ARROW_HEAD_LENGTH * r)[:, None]
    return instances(basis_from_y(v), tail, np.ones(3), np.stack([r, shaft], axis=1), color)


def shadow_casters(shape: np.ndarray) -> np.ndarray:
    """(K,7) segments a, b and radius approximating each capsule/ellipsoid/box instance: the
    segment runs along the longest local axis, the radius is the middle extent."""
    k = len(shape)
    if k == 0:
        return np.zeros((0, 7), np.float32)
    rot = shape[:, _ROT].reshape(k, 3, 3)  # rows are the rotation's columns
    r, half = shape[:, 15], shape[:, 16]
    ext = shape[:, _SCALE] * r[:, None]
    ext[:, 1] += half * shape[:, 13]
    order = np.argsort(ext, axis=1)
    rows = np.arange(k)
    radius = ext[rows, order[:, 1]]
    seg = np.maximum(ext[rows, order[:, 2]] - radius, 0.0)
    axis = rot[rows, order[:, 2]]
    c = shape[:, _POS]
    out = np.empty((k, 7), np.float32)
    out[:, 0:3] = c - axis * seg[:, None]
    out[:, 3:6] = c + axis * seg[:, None]
    out[:, 6] = radius
    return out


def _empty() -> np.ndarray:
    return np.zeros((0, INSTANCE_FLOATS), np.float32)


@dataclass
class Scene:
    """One frame's content. ``owners`` (K,2) gives, for each row of ``capsules``, the character
    index and body-part index it belongs to (-1 for scenery), so a ray hit names a body point;
    ``casts`` which of them cast shadows.
    ``hud`` holds (anchor, text) blocks, anchor one of top-left, top-right, bottom-left,
    bottom-right, center."""

    capsules: np.ndarray = field(default_factory=_empty)
    boxes: np.ndarray = field(default_factory=_empty)
    arrows: np.ndarray = field(default_factory=_empty)
    on_top: np.ndarray = field(default_factory=_empty)  # capsule-mesh markers over everything
    overlay: np.ndarray = field(default_factory=_empty)  # translucent shapes over the scene
    owners: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int32))
    casts: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    hud: list[tuple[str, str]] = field(default_factory=list)

    def add_capsules(self, rows: np.ndarray, owners: np.ndarray | None = None,
                     casts: np.ndarray | None = None) -> None:
        """Append capsule-mesh rows; ``casts`` says which cast a shadow (default all)."""
        self.capsules = np.concatenate([self.capsules, rows])
        own = np.full((len(rows), 2), -1, np.int32) if owners is None else owners
        self.owners = np.concatenate([self.owners, own.astype(np.int32)])
        cast = np.ones(len(rows), bool) if casts is None else np.asarray(casts, bool)
        self.casts = np.concatenate([self.casts, cast])

    def add_boxes(self, rows: np.ndarray) -> None:
        self.boxes = np.concatenate([self.boxes, rows])

    def add_arrows(self, rows: np.ndarray) -> None:
        self.arrows = np.concatenate([self.arrows, rows])

    def add_on_top(self, rows: np.ndarray) -> None:
        """Capsule-mesh rows drawn over everything, never hidden (impact points, contacts)."""
        self.on_top = np.concatenate([self.on_top, rows])

    def add_overlay(self, rows: np.ndarray) -> None:
        """Capsule-mesh rows drawn blended over the scene, under the arrows and the markers
        on top (the physics overlay's bodies, render.overlay)."""
        self.overlay = np.concatenate([self.overlay, rows])

    def casters(self) -> np.ndarray:
        """The shadow-casting capsule-mesh instances and every box, as soft-shadow casters."""
        return shadow_casters(np.concatenate([self.capsules[self.casts], self.boxes]))
