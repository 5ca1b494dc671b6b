"""Sample records: what every driver hands to the loop, in SI units.

A sample is stamped twice: ``t_arrival_ns`` when its bytes reached this process (the clock
the loop uses, ``time.perf_counter_ns`` or a simulated clock) and ``t_device`` (seconds, the
device's own clock) where the protocol carries one. ``valid`` False means: do not apply it;
the vectors of an invalid sample are zero and what was decoded is kept in
``extras["raw"]`` with the reason in ``extras["invalid"]``.

Vectors are numpy float64 arrays. Force samples are in the device's frame unless the device
has a mounting transform (then in the mount's target frame, see devices.calibration).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

ZERO3 = np.zeros(3)
IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


@dataclass(slots=True, kw_only=True)
class Sample:
    """Common fields of every sample."""

    kind: ClassVar[str] = "sample"
    VECTORS: ClassVar[tuple[str, ...]] = ()

    t_arrival_ns: int
    valid: bool = True
    t_device: float | None = None
    seq: int = 0
    extras: dict[str, Any] = field(default_factory=dict)

    def invalidate(self, reason: str) -> None:
        """Mark invalid: zero the vectors, keep what was decoded in extras['raw']."""
        if self.valid:
            self.extras["raw"] = {k: getattr(self, k).copy() for k in self.VECTORS}
        self.valid = False
        self.extras.setdefault("invalid", reason)
        for k in self.VECTORS:
            setattr(self, k, np.zeros_like(getattr(self, k)))


@dataclass(slots=True, kw_only=True)
class ForceSample(Sample):
    """Force (N) and torque (N·m, about the sensor origin)."""

    kind: ClassVar[str] = "force"
    VECTORS: ClassVar[tuple[str, ...]] = ("force", "torque")

    force: np.ndarray = field(default_factory=lambda: ZERO3.copy())
    torque: np.ndarray = field(default_factory=lambda: ZERO3.copy())


@dataclass(slots=True, kw_only=True)
class PoseSample(Sample):
    """Position (m) and orientation (unit quaternion w, x, y, z) of a pose input."""

    kind: ClassVar[str] = "pose"
    VECTORS: ClassVar[tuple[str, ...]] = ("position", "orientation")

    position: np.ndarray = field(default_factory=lambda: ZERO3.copy())
    orientation: np.ndarray = field(default_factory=lambda: IDENTITY_QUAT.copy())
    buttons: int = 0  # bitmask, bit i = button i pressed

    def invalidate(self, reason: str) -> None:
        Sample.invalidate(self, reason)
        self.orientation = IDENTITY_QUAT.copy()


@dataclass(slots=True, kw_only=True)
class HandleSample(PoseSample):
    """A haptic handle: pose, linear (m/s) and angular (rad/s) velocity, buttons, and the
    force (N, device frame) that was commanded to it last."""

    kind: ClassVar[str] = "handle"
    VECTORS: ClassVar[tuple[str, ...]] = (
        "position", "orientation", "velocity", "angular_velocity", "force_command")

    velocity: np.ndarray = field(default_factory=lambda: ZERO3.copy())
    angular_velocity: np.ndarray = field(default_factory=lambda: ZERO3.copy())
    force_command: np.ndarray = field(default_factory=lambda: ZERO3.copy())
