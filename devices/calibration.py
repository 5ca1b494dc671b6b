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

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from common import rotations as rot
from common.configfile import Section
from common.errors import ConfigError

TARGETS = ("sensor", "world", "body")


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
        return rot.from_matrix(self.rotation)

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
        return rot.mul(np.broadcast_to(self.rotation_quat, q.shape), q)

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
            kw["rotation"] = rot.to_matrix(rot.from_euler_xyz(mount.vector("rotation_deg", 3)))
        if mount.has("quaternion"):
            q = mount.vector("quaternion", 4)
            if np.linalg.norm(q) < 1e-9:
                raise mount.error("quaternion", "must not be zero")
            kw["rotation"] = rot.to_matrix(rot.normalize(np.asarray(q)))
        if mount.has("translation"):
            kw["translation"] = mount.vector("translation", 3)
        kw["target"] = mount.str("target", "world" if mount.data else "sensor", choices=TARGETS)
        return cls(**kw)
