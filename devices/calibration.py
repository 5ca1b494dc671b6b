"""Per-device calibration: scale, offset, bias (tare) and the mounting transform.

Applied in this order to a force sensor's decoded wrench w = (fx, fy, fz, tx, ty, tz)::

    w' = scale * w + offset - bias          (sensor frame; bias set by tare)
    F  = R @ w'[:3],  T = R @ w'[3:]        (rotated into the mount's target frame)

The torque stays about the sensor origin, which sits at ``translation`` in the target frame:
the point where the router applies the force (a world point, or a body point in the
character's S_r when ``target = "body"``). For pose inputs and handles scale, offset and bias
act on the position (first three entries), and the position is mapped ``p = R p' + t``.

Range checks use ``scale * w + offset`` (what the sensor measured), before bias and mount.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from interact.configfile import Section
from interact.errors import ConfigError

TARGETS = ("sensor", "world", "body")


def rotation_from_euler_deg(angles: Sequence[float]) -> np.ndarray:
    """Rotation matrix for rotations about fixed x, then y, then z (degrees)."""
    rx, ry, rz = (math.radians(a) for a in angles)
    cx, sx, cy, sy, cz, sz = (math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry),
                              math.cos(rz), math.sin(rz))
    mx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    my = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    mz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return mz @ my @ mx


def rotation_from_quat(q: Sequence[float]) -> np.ndarray:
    """Rotation matrix of the quaternion (w, x, y, z), normalised."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_from_rotation(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = np.trace(m)
    if t > 0:
        s = 2.0 * math.sqrt(t + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0] * 4
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    return np.asarray(q) * (1 if q[0] >= 0 else -1)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (w, x, y, z); broadcasts over leading axes."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def six_vector(values: float | Sequence[float], what: str) -> np.ndarray:
    """One number (for all six channels) or six numbers, as a float array of 6."""
    arr = np.asarray(values, float)
    if arr.ndim == 0:
        arr = np.full(6, float(arr))
    if arr.shape != (6,):
        raise ValueError(f"{what} must be one number or 6 numbers")
    return arr.astype(float).copy()


@dataclass
class Calibration:
    """Scale/offset/bias per channel and the mount (rotation, translation, target frame)."""

    scale: np.ndarray = field(default_factory=lambda: np.ones(6))
    offset: np.ndarray = field(default_factory=lambda: np.zeros(6))
    bias: np.ndarray = field(default_factory=lambda: np.zeros(6))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))
    target: str = "sensor"

    def __post_init__(self) -> None:
        self.scale = six_vector(self.scale, "scale")
        self.offset = six_vector(self.offset, "offset")
        self.bias = six_vector(self.bias, "bias")
        self.rotation = np.asarray(self.rotation, float).reshape(3, 3)
        self.translation = np.asarray(self.translation, float).reshape(3)
        if self.target not in TARGETS:
            raise ValueError(f"mount target must be one of {', '.join(TARGETS)}")
        self._identity_rot = bool(np.array_equal(self.rotation, np.eye(3)))

    @property
    def rotation_quat(self) -> np.ndarray:
        return quat_from_rotation(self.rotation)

    def measured(self, w: np.ndarray) -> np.ndarray:
        """scale * w + offset for (N, 6) raw values: what the sensor measured, in SI."""
        return w * self.scale + self.offset

    def mount_wrench(self, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bias removed and rotated into the target frame: (forces (N,3), torques (N,3))."""
        w = measured - self.bias
        if self._identity_rot:
            return w[:, :3], w[:, 3:]
        return w[:, :3] @ self.rotation.T, w[:, 3:] @ self.rotation.T

    def mount_position(self, measured: np.ndarray) -> np.ndarray:
        """(N, 3) measured positions, bias removed, into the target frame (R p + t)."""
        return (measured - self.bias[:3]) @ self.rotation.T + self.translation

    def mount_direction(self, v: np.ndarray) -> np.ndarray:
        """(N, 3) free vectors (velocities) into the target frame."""
        return v * self.scale[:3] @ self.rotation.T

    def mount_orientation(self, q: np.ndarray) -> np.ndarray:
        """(N, 4) device orientations into the target frame (q' = q_R * q)."""
        if self._identity_rot:
            return q
        return quat_mul(np.broadcast_to(self.rotation_quat, q.shape), q)

    def to_device_force(self, force: np.ndarray) -> np.ndarray:
        """A force in the target frame back into the device frame (for force commands)."""
        return np.asarray(force, float) @ self.rotation

    @classmethod
    def from_sections(cls, cal: Section, mount: Section) -> Calibration:
        """Read ``[calibration]`` (scale, offset, bias) and ``[mount]`` of a device file."""
        kw: dict = {}
        for key in ("scale", "offset", "bias"):
            if cal.has(key):
                v = cal.data[key]
                kw[key] = cal.float(key) if isinstance(v, int | float) else cal.vector(key, 6)
        if mount.has("rotation_deg") and mount.has("quaternion"):
            raise ConfigError(f"{mount.where('quaternion')}: give rotation_deg or quaternion, "
                              "not both")
        if mount.has("rotation_deg"):
            kw["rotation"] = rotation_from_euler_deg(mount.vector("rotation_deg", 3))
        if mount.has("quaternion"):
            q = mount.vector("quaternion", 4)
            if np.linalg.norm(q) < 1e-9:
                raise mount.error("quaternion", "must not be zero")
            kw["rotation"] = rotation_from_quat(q)
        if mount.has("translation"):
            kw["translation"] = mount.vector("translation", 3)
        kw["target"] = mount.str("target", "world" if mount.data else "sensor", choices=TARGETS)
        return cls(**kw)
