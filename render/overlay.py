"""The physics overlay (window key O, ``--overlay``): what MuJoCo simulates, drawn over the
displayed pose, as MuJoCo's own viewer shows it, for when a reaction looks wrong.

- the physics body: the ellipsoid trunk and the capsule of feet (sim.model.BodyShape) at the
  rigid body's pose, translucent over the character;
- the contacts MuJoCo resolved on it (sim.contacts), each a small marker with its normal
  force as a short arrow;
- the centre of pressure on the floor, a flat disc: where the floor's reaction acts (while
  the controller balances, its β, the virtual foot where its floor force is applied), with
  the region it may move in (the stance foot's ellipse, cop_front / cop_back / cop_side of
  ``[controller]``) outlined around the stance foot.

Snapshots without contacts (files made before they were recorded) get the body only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common import rotations as rot
from render import scene as S
from sim.body import BodyShape
from sim.config import SimConfig, load_sim_config
from sim.contacts import Contacts
from sim.state import heading_vector

BODY_COLOR = (0.55, 0.90, 1.0)
BODY_ALPHA = 0.38
CONTACT_COLOR = (1.0, 0.22, 0.78)  # magenta: no character wears it, nor the push arrows
CONTACT_RADIUS = 0.025  # m
CONTACT_ARROW_RADIUS = 0.012  # m
CONTACT_M_PER_N = 1.0 / 1500.0  # standing on two contacts: 0.13 m each
CONTACT_MIN_LENGTH = 0.1  # m
CONTACT_MAX_LENGTH = 0.5
COP_COLOR = (1.0, 0.86, 0.08)  # yellow
COP_RADIUS = 0.045  # m, the disc on the floor
COP_THICKNESS = 0.004  # m, its half height
FOOT_RADIUS = 0.015  # m, the stance foot's centre
REGION_SEGMENTS = 32
REGION_RADIUS = 0.006  # m, the outline's thickness
FORCE_EPS = 1e-6  # N
LEGEND = "physics overlay: the body, contacts + normal force (magenta), centre of pressure " \
         "in the feet's region (yellow)"


@dataclass
class PhysicsOverlay:
    """What the overlay draws of each character, and whether it does (``on``). ``shape``
    is the body MuJoCo simulates; ``cop_axes`` the CoP region's semi-axes (front, back,
    side) around the stance foot."""

    shape: BodyShape
    cop_axes: tuple[float, float, float]
    on: bool = False

    @classmethod
    def of_config(cls, cfg: SimConfig | None = None, on: bool = False) -> PhysicsOverlay:
        """For the world of ``cfg`` (default: the shipped config, configs/paper.toml)."""
        cfg = cfg if cfg is not None else load_sim_config()
        k = cfg.controller
        return cls(BodyShape.of_character(cfg.character), (k.cop_front, k.cop_back,
                                                           k.cop_side), on)

    def body(self, r: np.ndarray, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Capsule-mesh rows of the trunks (N) and of the feet (N) at the rigid bodies'
        poses ``r`` (N, 3), ``quat`` (N, 4)."""
        r = np.asarray(r, float).reshape(-1, 3)
        m = rot.to_matrix(np.asarray(quat, float).reshape(-1, 4))
        s = self.shape
        color = (*BODY_COLOR, BODY_ALPHA)
        trunk = S.ellipsoids(r + m @ np.asarray(s.trunk_center), m, np.asarray(s.trunk_half),
                             color)
        feet = r + m @ np.asarray(s.feet_center)
        across = m[:, :, 0] * s.feet_half_length
        return trunk, S.capsules(feet - across, feet + across, s.feet_radius, color)

    def add(self, scene: S.Scene, r: np.ndarray, quat: np.ndarray,
            contacts: Contacts | None, upright: np.ndarray) -> None:
        """The overlay of N characters into ``scene``: their bodies as ``overlay`` rows,
        their contacts and centres of pressure (when known) on top, each CoP region where
        the character is ``upright`` (N,) (where the controller balances it)."""
        scene.add_overlay(np.concatenate(self.body(r, quat)))
        if contacts is None:
            return
        self._contacts(scene, contacts.point.reshape(-1, 3), contacts.force.reshape(-1, 3))
        self._pressure(scene, contacts, np.asarray(quat, float).reshape(-1, 4),
                       np.asarray(upright, bool))

    @staticmethod
    def _contacts(scene: S.Scene, point: np.ndarray, force: np.ndarray) -> None:
        mag = np.linalg.norm(force, axis=1)
        on = mag > FORCE_EPS
        if not on.any():
            return
        p, f, mag = point[on], force[on], mag[on]
        length = np.clip(mag * CONTACT_M_PER_N, CONTACT_MIN_LENGTH, CONTACT_MAX_LENGTH)
        v = f / mag[:, None] * length[:, None]
        scene.add_arrows(S.arrows(p + v, v, CONTACT_ARROW_RADIUS, CONTACT_COLOR))
        scene.add_on_top(S.spheres(p, CONTACT_RADIUS, CONTACT_COLOR))

    def _pressure(self, scene: S.Scene, c: Contacts, quat: np.ndarray,
                  upright: np.ndarray) -> None:
        pressed = c.normal > FORCE_EPS
        if pressed.any():
            cop = np.zeros((int(pressed.sum()), 3))
            cop[:, ::2] = c.cop[pressed]
            cop[:, 1] = COP_THICKNESS
            scene.add_on_top(S.ellipsoids(cop, np.eye(3), np.array(
                [COP_RADIUS, COP_THICKNESS, COP_RADIUS]), COP_COLOR))
        if upright.any():
            outline = cop_region(c.foot[upright], heading_vector(quat[upright]), self.cop_axes)
            a = outline.reshape(-1, 3)
            b = np.roll(outline, -1, axis=1).reshape(-1, 3)
            scene.add_on_top(S.capsules(a, b, REGION_RADIUS, COP_COLOR))
            foot = np.zeros((int(upright.sum()), 3))
            foot[:, ::2] = c.foot[upright]
            scene.add_on_top(S.spheres(foot, FOOT_RADIUS, COP_COLOR))


def cop_region(foot: np.ndarray, heading: np.ndarray, axes: tuple[float, float, float],
               segments: int = REGION_SEGMENTS) -> np.ndarray:
    """(N, segments, 3) points on the floor around each stance ``foot`` (N, 2: x, z) on the
    edge of the CoP's region: semi-axes ``axes`` front and back along the heading e_zc
    (``heading`` (N, 2), sim.state.heading_vector) and to either side along e_xc, the
    ellipse the controller keeps β in (sim.controller._ellipse_norm)."""
    front, back, side = axes
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    fwd = np.cos(phi) * np.where(np.cos(phi) > 0.0, front, back)
    lat = np.sin(phi) * side
    ezc = np.asarray(heading, float)  # (x, z)
    exc = np.stack([ezc[:, 1], -ezc[:, 0]], axis=1)
    xz = (np.asarray(foot, float)[:, None, :] + fwd[None, :, None] * ezc[:, None, :]
          + lat[None, :, None] * exc[:, None, :])
    out = np.zeros((*xz.shape[:2], 3))
    out[..., ::2] = xz
    out[..., 1] = REGION_RADIUS
    return out
