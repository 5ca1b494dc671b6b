"""The shape of a character's rigid body (paper §6.1): an ellipsoid trunk on a narrow capsule
of feet, in S_r. The MuJoCo model is built from it (sim/model.py) and viewers draw it (the
renderer's physics overlay, Foxglove's scene); this module imports no MuJoCo, so they can."""

from __future__ import annotations

from dataclasses import dataclass

from sim.config import CharacterConfig


@dataclass(frozen=True)
class BodyShape:
    """One character's collision geometry in S_r: the geoms sim.model.build_mjcf writes."""

    trunk_center: tuple[float, float, float]
    trunk_half: tuple[float, float, float]  # the ellipsoid's semi-axes along S_r's x, y, z
    feet_center: tuple[float, float, float]
    feet_radius: float
    feet_half_length: float  # of the capsule's segment, along x

    @classmethod
    def of_character(cls, ch: CharacterConfig) -> BodyShape:
        return cls((0.0, ch.trunk_center - ch.com_height, 0.0),
                   (ch.trunk_half_width, ch.trunk_half_height, ch.trunk_half_depth),
                   (0.0, ch.foot_radius - ch.com_height, 0.0), ch.foot_radius,
                   ch.foot_half_width)
