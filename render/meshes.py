"""Unit meshes generated in code, shaped so one instanced draw call serves every size.

Each mesh is an (V, 7) float32 array of vertices ``x y z nx ny nz side`` plus a uint32 index
array. The vertex shader places a vertex at ``(pos * params.x + (0, side * params.y, 0)) *
scale``: ``side`` (-1, 0 or +1) is what lets one capsule mesh take any radius and length, and
one arrow mesh any shaft length with a head of fixed proportions.
"""

from __future__ import annotations

import numpy as np

Mesh = tuple[np.ndarray, np.ndarray]


def _grid_indices(rows: int, cols: int, offset: int = 0) -> np.ndarray:
    """Two triangles per cell of a (rows+1) x (cols+1) vertex grid, counter-clockwise outward."""
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    a = r * (cols + 1) + c
    b = a + cols + 1
    quads = np.stack([a, a + 1, b, a + 1, b + 1, b], axis=-1).reshape(-1)
    return (quads + offset).astype(np.uint32)


def capsule(segments: int = 16, rings: int = 6) -> Mesh:
    """A capsule along y: a unit sphere split at the equator, halves pushed to side -1 / +1.

    With half-length 0 it is a sphere; with a non-uniform scale it is an ellipsoid.
    ``rings`` is the number of latitude bands per hemisphere.
    """
    verts = []
    # latitude from the bottom pole (-pi/2) to the top pole (+pi/2); the equator appears twice,
    # once for each half, so the cylinder between them is one band of the grid.
    lats = np.concatenate(
        [np.linspace(-np.pi / 2, 0, rings + 1), np.linspace(0, np.pi / 2, rings + 1)]
    )
    sides = np.concatenate([-np.ones(rings + 1), np.ones(rings + 1)])
    lon = np.linspace(0, 2 * np.pi, segments + 1)
    for lat, side in zip(lats, sides, strict=True):
        n = np.stack(
            [np.cos(lat) * np.sin(lon), np.full_like(lon, np.sin(lat)), np.cos(lat) * np.cos(lon)],
            axis=-1,
        )
        verts.append(np.concatenate([n, n, np.full((lon.size, 1), side)], axis=1))
    v = np.concatenate(verts).astype(np.float32)
    return v, _grid_indices(2 * rings + 1, segments)


def box() -> Mesh:
    """A cube with half-extent 1 and flat normals (24 vertices)."""
    verts, idx = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u = np.zeros(3)
            u[(axis + 1) % 3] = 1.0
            w = np.cross(n, u)
            base = len(verts)
            for du, dw in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                verts.append([*(n + du * u + dw * w), *n, 0.0])
            idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    return np.asarray(verts, np.float32), np.asarray(idx, np.uint32)


def arrow(segments: int = 12, head_radius: float = 2.4, head_length: float = 6.0) -> Mesh:
    """An arrow along +y in units of the shaft radius: shaft from y=0 up to y=params.y, then a
    cone of ``head_length`` shaft radii. The tip is at ``params.y + head_length * params.x``."""
    lon = np.linspace(0, 2 * np.pi, segments + 1)
    ring = np.stack([np.sin(lon), np.zeros_like(lon), np.cos(lon)], axis=-1)
    verts: list[np.ndarray] = []
    idx: list[np.ndarray] = []

    def add(pos: np.ndarray, nrm: np.ndarray, side: float) -> int:
        start = sum(len(v) for v in verts)
        verts.append(np.concatenate([pos, nrm, np.full((len(pos), 1), side)], axis=1))
        return start

    # shaft: bottom ring (side 0) and top ring (side 1), radial normals
    b = add(ring, ring, 0.0)
    add(ring, ring, 1.0)
    idx.append(_grid_indices(1, segments, b))
    # bottom cap
    c = add(np.zeros((1, 3)), np.array([[0.0, -1.0, 0.0]]), 0.0)
    rim = add(ring, np.tile([0.0, -1.0, 0.0], (lon.size, 1)), 0.0)
    idx.append(np.stack([np.full(segments, c), rim + np.arange(1, segments + 1),
                         rim + np.arange(segments)], axis=1).reshape(-1))
    # head underside (flat annulus) and cone
    slope = head_radius / head_length
    cone_n = ring + np.array([0.0, slope, 0.0])
    cone_n /= np.linalg.norm(cone_n, axis=1, keepdims=True)
    down = np.tile([0.0, -1.0, 0.0], (lon.size, 1))
    under = add(ring * head_radius, down, 1.0)
    add(ring, down, 1.0)  # inner edge of the annulus: the next grid row after `under`
    idx.append(_grid_indices(1, segments, under).reshape(-1, 3)[:, ::-1].reshape(-1))
    base = add(ring * head_radius, cone_n, 1.0)
    tip = add(np.tile([0.0, head_length, 0.0], (lon.size, 1)), cone_n, 1.0)
    idx.append(np.stack([base + np.arange(segments), base + np.arange(1, segments + 1),
                         tip + np.arange(segments)], axis=1).reshape(-1))
    return np.concatenate(verts).astype(np.float32), np.concatenate(idx).astype(np.uint32)


ARROW_HEAD_LENGTH = 6.0  # in shaft radii; keep equal to arrow()'s default


def quad() -> np.ndarray:
    """Corners of a unit square as a triangle strip, (4, 2) float32 in [0, 1]."""
    return np.array([[0, 0], [1, 0], [0, 1], [1, 1]], np.float32)


def floor_grid(half_size: float = 300.0, cells: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """A square of (cells x cells) quads in the xz plane, (V, 2) float32 and indices; facing
    up (+y). Tessellated so that fog can be computed per vertex."""
    g = np.linspace(-half_size, half_size, cells + 1, dtype=np.float32)
    x, z = np.meshgrid(g, g, indexing="ij")
    return np.stack([x.ravel(), z.ravel()], axis=1), _grid_indices(cells, cells)
