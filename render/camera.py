"""An orbit camera: a target, azimuth/elevation/distance around it, a perspective lens.

Azimuth 0 puts the eye on the +z side of the target looking toward -z, i.e. facing a character
that stands at the origin facing +z (the paper's world frame: y up). Angles are radians here;
the CLI takes degrees. Matrices are row-major numpy (``M @ column_vector``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from common.errors import UserError


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """World-to-camera matrix (camera looks down its -z), 4x4 row-major."""
    up = np.array([0.0, 1.0, 0.0]) if up is None else up
    f = target - eye
    f = f / np.linalg.norm(f)
    s = np.cross(f, up)
    if np.linalg.norm(s) < 1e-9:  # looking straight up or down
        s = np.cross(f, np.array([0.0, 0.0, -1.0]))
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y: float, aspect: float, near: float, far: float) -> np.ndarray:
    """OpenGL clip-space projection, 4x4 row-major."""
    t = 1.0 / math.tan(fov_y / 2)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = t / aspect, t
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


@dataclass
class Camera:
    """Orbit camera. ``follow``: the target tracks the characters' centre; ``auto_distance``:
    the distance is fitted once to how far the characters spread (both set by the renderers
    of a trajectory or a live session, not by the camera itself)."""

    target: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.8, 0.0]))
    azimuth: float = math.radians(35.0)
    elevation: float = math.radians(12.0)
    distance: float = 4.5
    fov_y: float = math.radians(40.0)
    near: float = 0.05
    far: float = 2000.0
    follow: bool = True
    auto_distance: bool = True

    def copy(self) -> Camera:
        return replace(self, target=np.array(self.target, float))

    @property
    def eye(self) -> np.ndarray:
        ce = math.cos(self.elevation)
        offset = np.array(
            [ce * math.sin(self.azimuth), math.sin(self.elevation), ce * math.cos(self.azimuth)]
        )
        return np.asarray(self.target, float) + self.distance * offset

    def view(self) -> np.ndarray:
        return look_at(self.eye, np.asarray(self.target, float))

    def projection(self, aspect: float) -> np.ndarray:
        return perspective(self.fov_y, aspect, self.near, self.far)

    def view_projection(self, width: int, height: int) -> np.ndarray:
        return self.projection(width / height) @ self.view()

    def orbit(self, d_azimuth: float, d_elevation: float) -> None:
        """Turn around the target; elevation stays between just above the floor and overhead."""
        self.azimuth = (self.azimuth + d_azimuth) % (2 * math.pi)
        self.elevation = min(max(self.elevation + d_elevation, math.radians(-5)),
                             math.radians(89))

    def zoom(self, factor: float) -> None:
        self.distance = min(max(self.distance * factor, 0.5), 150.0)

    def project(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """World points (..., 3) to pixel coordinates (..., 2), origin top-left, y down."""
        p = np.asarray(points, float)
        h = np.concatenate([p, np.ones(p.shape[:-1] + (1,))], axis=-1)
        clip = h @ self.view_projection(width, height).T
        ndc = clip[..., :3] / clip[..., 3:4]
        return np.stack([(ndc[..., 0] + 1) * 0.5 * width, (1 - ndc[..., 1]) * 0.5 * height], -1)

    def ray(self, px: float, py: float, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """The world ray (origin, unit direction) through pixel (px, py), origin top-left."""
        inv = np.linalg.inv(self.view_projection(width, height))
        ndc = np.array([2 * px / width - 1, 1 - 2 * py / height])
        near = inv @ np.array([ndc[0], ndc[1], -1.0, 1.0])
        far = inv @ np.array([ndc[0], ndc[1], 1.0, 1.0])
        a, b = near[:3] / near[3], far[:3] / far[3]
        d = b - a
        return a, d / np.linalg.norm(d)

    def frame_points(self, points: np.ndarray, margin: float = 1.1, aspect: float = 16 / 9
                     ) -> None:
        """Aim at the points' bounding box centre and move in or out (keeping the angles)
        until every point is inside the view, with ``margin`` to spare."""
        p = np.asarray(points, float).reshape(-1, 3)
        self.target = (p.min(0) + p.max(0)) / 2
        view = look_at(self.eye, np.asarray(self.target, float))
        rel = p - self.target
        x, y = rel @ view[0, :3], rel @ view[1, :3]
        toward = rel @ -view[2, :3]  # along the line of sight, away from the eye
        ty = math.tan(self.fov_y / 2) / margin
        tx = ty * aspect
        need = np.maximum(np.abs(x) / tx, np.abs(y) / ty) - toward
        self.distance = max(float(need.max()), 1.0)


def parse_camera(spec: str | None) -> Camera:
    """``--camera`` text: comma-separated ``key=value`` with keys azimuth, elevation (degrees),
    distance (m), target (x:y:z), fov (degrees) and follow (0/1); e.g.
    ``azimuth=90,elevation=20,distance=6``. Given a target, follow defaults to 0."""
    cam = Camera()
    if not spec:
        return cam
    follow_set = target_set = False
    for item in spec.split(","):
        key, sep, value = item.partition("=")
        key = key.strip()
        try:
            if not sep:
                raise ValueError
            if key in ("azimuth", "az"):
                cam.azimuth = math.radians(float(value))
            elif key in ("elevation", "el"):
                cam.elevation = math.radians(float(value))
            elif key in ("distance", "dist"):
                cam.distance = float(value)
                cam.auto_distance = False
                if cam.distance <= 0:
                    raise ValueError
            elif key == "fov":
                cam.fov_y = math.radians(float(value))
                if not 1 <= float(value) <= 170:
                    raise ValueError
            elif key == "target":
                xyz = [float(v) for v in value.split(":")]
                if len(xyz) != 3:
                    raise ValueError
                cam.target = np.array(xyz)
                target_set = True
            elif key == "follow":
                cam.follow = value.strip() not in ("0", "false", "no")
                follow_set = True
            else:
                raise UserError(
                    f"--camera {spec!r}: unknown key {key!r} (azimuth, elevation, distance, "
                    "target, fov, follow)"
                )
        except ValueError:
            raise UserError(f"--camera {spec!r}: bad value in {item!r}") from None
    if target_set and not follow_set:
        cam.follow = False
    return cam
