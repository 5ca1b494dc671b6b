"""The rigid-body space R = {r, θ, ṙ, θ̇} of paper §4.1, computed for N characters at once.

Frames: world y up; S_r the body frame (e_yr toward the head, e_zr toward the face);
S_c the heading frame: e_yc = world up, e_zc = the horizontal heading, e_xc = e_yc × e_zc.
The heading comes from the swing–twist decomposition of the orientation about the vertical,
which stays well defined while the body lies on its face or back (a horizontal projection of
e_zr would not). θ follows §4.1's formulas literally:

    sin θx = e_yr · e_xc   (lean toward the character's left: sideways)
    sin θz = e_yr · e_zc   (lean forward; face down is +π/2, face up −π/2)
    θy     = arccos(e_zc · e_z) · sgn((e_zc × e_z)_y)   (grows for a clockwise turn seen
                                                        from above)

θ̇ is the exact derivative of those formulas given the angular velocity, with the heading
rate taken as the vertical component of the angular velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STATE_NAMES = ("upright", "falling", "fallen", "standing_up")
UPRIGHT, FALLING, FALLEN, STANDING_UP = range(4)

BEHAVIOR_NAMES = ("walk_and_fall", "stand_up")
WALK_AND_FALL, STAND_UP = range(2)


@dataclass
class CharacterState:
    """A snapshot of every character, world frame, SI units; arrays are copies."""

    time: float
    r: np.ndarray  # (N, 3) centre of mass
    rdot: np.ndarray  # (N, 3)
    theta: np.ndarray  # (N, 3) θx, θy, θz
    theta_dot: np.ndarray  # (N, 3)
    quat: np.ndarray  # (N, 4) w, x, y, z: world-from-S_r
    rot: np.ndarray  # (N, 3, 3) world-from-S_r
    omega: np.ndarray  # (N, 3) angular velocity, world frame
    state: np.ndarray  # (N,) index into STATE_NAMES
    behavior: np.ndarray  # (N,) index into BEHAVIOR_NAMES

    @property
    def n(self) -> int:
        return len(self.r)


def tilt_angle(rot: np.ndarray) -> np.ndarray:
    """Angle of e_yr from the vertical for orientations ``rot`` (N, 3, 3): 0 upright,
    π/2 lying, π upside down."""
    return np.arccos(np.minimum(np.maximum(rot[:, 1, 1], -1.0), 1.0))


def heading_angle(quat: np.ndarray) -> np.ndarray:
    """ψ, the twist of ``quat`` (N, 4) about the vertical: e_zc = (sin ψ, 0, cos ψ).
    ψ is counter-clockwise seen from above; θy = −ψ."""
    return 2.0 * np.arctan2(quat[:, 2], quat[:, 0])


def heading_vector(quat: np.ndarray) -> np.ndarray:
    """e_zc's horizontal components (N, 2), (sin ψ, cos ψ) for ψ = :func:`heading_angle`,
    worked out from the twist's half angle without trigonometry (the controller asks for it
    every step)."""
    w, y = quat[:, 0], quat[:, 2]
    w2, y2 = w * w, y * y
    inv = 1.0 / np.maximum(w2 + y2, 1e-12)
    out = np.empty((len(quat), 2))
    out[:, 0] = 2.0 * w * y * inv
    out[:, 1] = (w2 - y2) * inv
    return out


def heading_frame(psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(e_xc, e_zc), each (N, 3), for heading angles ψ."""
    s, c = np.sin(psi), np.cos(psi)
    exc = np.zeros((len(psi), 3))
    ezc = np.zeros((len(psi), 3))
    exc[:, 0], exc[:, 2] = c, -s
    ezc[:, 0], ezc[:, 2] = s, c
    return exc, ezc


def rigid_body_angles(
    rot: np.ndarray, quat: np.ndarray, omega: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """θ (N, 3), θ̇ (N, 3) and the heading frame (e_xc, e_zc) from orientation (matrix and
    quaternion) and world ω. Written out per component: this runs every control step."""
    psi = heading_angle(quat)
    exc, ezc = heading_frame(psi)
    c, s = exc[:, 0], ezc[:, 0]
    ex, ey, ez = rot[:, 0, 1], rot[:, 1, 1], rot[:, 2, 1]  # e_yr
    wx, wy, wz = omega[:, 0], omega[:, 1], omega[:, 2]
    sx = np.minimum(np.maximum(ex * c - ez * s, -1.0), 1.0)  # e_yr · e_xc
    sz = np.minimum(np.maximum(ex * s + ez * c, -1.0), 1.0)  # e_yr · e_zc
    theta = np.empty((len(rot), 3))
    theta[:, 0] = np.arcsin(sx)
    theta[:, 1] = -wrap_angle(psi)
    theta[:, 2] = np.arcsin(sz)
    # d/dt e_yr = ω × e_yr; d/dt e_zc = ψ̇ e_xc; d/dt e_xc = −ψ̇ e_zc; ψ̇ taken as ω_y.
    dex = wy * ez - wz * ey
    dez = wx * ey - wy * ex
    theta_dot = np.empty_like(theta)
    theta_dot[:, 0] = (dex * c - dez * s - wy * sz) / np.maximum(np.sqrt(1.0 - sx * sx), 1e-6)
    theta_dot[:, 1] = -wy
    theta_dot[:, 2] = (dex * s + dez * c + wy * sx) / np.maximum(np.sqrt(1.0 - sz * sz), 1e-6)
    return theta, theta_dot, exc, ezc


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles into (−π, π]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)
