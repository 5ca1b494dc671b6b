"""The character controller of paper §4.2, vectorised over N characters.

Upright, each character is an inverted pendulum (eqs. 4–5) per vertical plane of S_c — the
sagittal plane (e_yc, e_zc) and the lateral plane (e_yc, e_xc), which §4.2 says are
equivalent. Linearised with mass M, inertia I about the centre of mass and rod length l (the
centre of mass above the soles), with the tilt φ, the velocity v along the plane's horizontal
axis, the friction force f at the virtual foot and the centre-of-pressure torque τ:

    M v̇ = f                     I φ̈ = M g l φ − l f + τ

An LQR (continuous Riccati equation) on x = (v − v₀, φ, φ̇) gives (f, τ) = −K x. The inputs are
then held to §4.2's constraints: τ = (β − α) f_N with the centre of pressure β within
[−cop_back, cop_front] (sagittal) or ±cop_side (lateral) of the contact point α, and
fFmin ≤ |f_F| ≤ fFmax with fFmax = min(μ f_N, max_leg_force). Heading (θy) gets a yaw torque
bounded by the stance's torsional friction. The wrench is applied at the virtual foot point;
while upright the character's geoms are frictionless (MuJoCo's friction would fight f_F), and
once it falls they get the floor's friction back, so it slides, stops and lies like a body.

The state machine (the paper's Figure 3, whose drawing is missing from the text, designed
from §4.2 and §6.1):

    upright ──tilt > fall_tilt──▶ falling ──lying and at rest──▶ fallen
       ▲        ◀──tilt < recover_tilt, slow──┘                      │ AI: B = stand_up
       └──── path done, tilt < upright_tilt ◀── standing_up ◀────────┘
                                       AI gives up (sideways, sliding) ──▶ fallen

Falling and fallen use PD braking of the horizontal velocity and the tilt rate (§4.2);
standing up tracks a smooth path that rotates the body about its feet back to upright.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from common import rotations as quat
from sim.config import SimConfig
from sim.state import (
    FALLEN,
    FALLING,
    STAND_UP,
    STANDING_UP,
    UPRIGHT,
    WALK_AND_FALL,
    tilt_angle,
    wrap_angle,
)

E_Y = np.array([0.0, 1.0, 0.0])


def pendulum_lqr_gain(cfg: SimConfig, inertia: float) -> np.ndarray:
    """The 2×3 LQR gain K for one plane: (f, τ) = −K (v − v₀, φ, φ̇)."""
    ch, k = cfg.character, cfg.controller
    m, rod, g = ch.mass, ch.com_height, cfg.world.gravity
    a = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, m * g * rod / inertia, 0.0]])
    b = np.array([[1.0 / m, 0.0], [0.0, 0.0], [-rod / inertia, 1.0 / inertia]])
    q = np.diag([k.q_velocity, k.q_tilt, k.q_tilt_rate])
    r = np.diag([k.r_force, k.r_torque])
    p = scipy.linalg.solve_continuous_are(a, b, q, r)
    return np.linalg.solve(r, b.T @ p)


@dataclass
class Kinematics:
    """What the controller reads of each character this step (world frame)."""

    r: np.ndarray  # (N, 3)
    v: np.ndarray  # (N, 3)
    quat: np.ndarray  # (N, 4)
    rot: np.ndarray  # (N, 3, 3)
    omega: np.ndarray  # (N, 3)
    theta: np.ndarray  # (N, 3)
    theta_dot: np.ndarray  # (N, 3)
    exc: np.ndarray  # (N, 3)
    ezc: np.ndarray  # (N, 3)


class Controller:
    """Per-character control state and the wrench law; one instance drives all N characters."""

    def __init__(self, cfg: SimConfig, n: int) -> None:
        self.cfg = cfg
        self.n = n
        inertia = cfg.character.inertia
        # Sagittal tilt turns about e_xc, lateral tilt about e_zc (body x and z when upright).
        self.k_sagittal = pendulum_lqr_gain(cfg, inertia[0])
        self.k_lateral = pendulum_lqr_gain(cfg, inertia[2])
        self.state = np.full(n, UPRIGHT, dtype=np.int64)
        self.state_since = np.zeros(n)
        self._all_upright = True
        self._no_change = np.zeros(n, dtype=bool)
        self.weight = cfg.character.mass * cfg.world.gravity
        # Standing-up path: start swing (axis, angle), heading twist, foot pivot.
        self.stand_axis = np.zeros((n, 3))
        self.stand_angle = np.zeros(n)
        self.stand_twist = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        self.stand_pivot = np.zeros((n, 3))

    @property
    def all_upright(self) -> bool:
        return self._all_upright

    def foot_point(self, kin: Kinematics) -> np.ndarray:
        """The virtual foot point: the soles, along −e_yr from the centre of mass."""
        return kin.r - self.cfg.character.com_height * kin.rot[:, :, 1]

    def foot_velocity(self, kin: Kinematics) -> np.ndarray:
        return kin.v + np.cross(kin.omega, self.foot_point(kin) - kin.r)

    def update_states(self, t: float, kin: Kinematics, behavior: np.ndarray) -> np.ndarray:
        """Advance the state machine; returns the mask of characters whose state changed."""
        k = self.cfg.controller
        tilt = tilt_angle(kin.rot)
        if self._all_upright and not (tilt > k.fall_tilt).any():
            return self._no_change
        speed = np.linalg.norm(kin.v, axis=1)
        rate = np.linalg.norm(kin.omega, axis=1)
        at_rest = (speed < k.rest_speed) & (rate < k.rest_rate)
        s = self.state
        new = s.copy()
        new[(s == UPRIGHT) & (tilt > k.fall_tilt)] = FALLING
        new[(s == FALLING) & (tilt < k.recover_tilt) & at_rest] = UPRIGHT
        new[(s == FALLING) & (tilt > k.lying_tilt) & at_rest] = FALLEN
        new[(s == FALLEN) & (tilt < k.recover_tilt) & at_rest] = UPRIGHT
        new[(s == FALLEN) & (behavior == STAND_UP)] = STANDING_UP
        progress = (t - self.state_since) / k.stand_duration
        done = (progress >= 1.0) & (tilt < k.upright_tilt) & (rate < k.rest_rate)
        new[(s == STANDING_UP) & done] = UPRIGHT
        new[(s == STANDING_UP) & (behavior == WALK_AND_FALL)] = FALLEN
        changed = new != s
        if changed.any():
            starting = changed & (new == STANDING_UP)
            if starting.any():
                self._plan_standing(starting, kin)
            self.state = new
            self.state_since = np.where(changed, t, self.state_since)
            self._all_upright = bool((new == UPRIGHT).all())
        return changed

    def _plan_standing(self, mask: np.ndarray, kin: Kinematics) -> None:
        """Record the swing to undo, the heading to keep, and the foot point to pivot about."""
        q = kin.quat[mask]
        twist = q * np.array([1.0, 0.0, 1.0, 0.0])
        twist = quat.normalize(twist + np.array([1e-12, 0.0, 0.0, 0.0]))
        swing = quat.mul(q, quat.conj(twist))
        rv = quat.log(swing)
        angle = np.linalg.norm(rv, axis=1)
        axis = np.where(angle[:, None] > 1e-9, rv / np.maximum(angle, 1e-9)[:, None], [1, 0, 0])
        pivot = self.foot_point(kin)[mask]
        pivot[:, 1] = 0.0
        self.stand_axis[mask] = axis
        self.stand_angle[mask] = angle
        self.stand_twist[mask] = twist
        self.stand_pivot[mask] = pivot

    def wrench(
        self,
        t: float,
        kin: Kinematics,
        v_target: np.ndarray,
        heading_goal: np.ndarray,
        in_contact: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Force and torque (N, 3) about each centre of mass, world frame, for this step."""
        force = np.zeros((self.n, 3))
        torque = np.zeros((self.n, 3))
        s = self.state
        up = s == UPRIGHT
        if up.any():
            self._balance(kin, v_target, heading_goal, in_contact, up, force, torque)
        braking = (s == FALLING) | (s == FALLEN)
        if braking.any():
            self._brake(kin, braking, force, torque)
        standing = s == STANDING_UP
        if standing.any():
            self._stand(t, kin, standing, force, torque)
        return force, torque

    def _balance(self, kin, v_target, heading_goal, in_contact, mask, force, torque) -> None:
        """The upright law, written out per component: it runs for every character at 1 kHz
        and numpy's per-call overhead, not arithmetic, is its cost."""
        cfg, k = self.cfg, self.cfg.controller
        m = slice(None) if mask.all() else mask
        c, s = kin.exc[m, 0], kin.ezc[m, 0]  # e_xc = (c, 0, -s), e_zc = (s, 0, c)
        dvx = kin.v[m, 0] - v_target[m, 0]
        dvz = kin.v[m, 2] - v_target[m, 2]
        f_n = np.where(in_contact[m], self.weight, 0.0)
        # Sagittal plane: lean forward θz, velocity along e_zc, CoP torque about e_xc.
        # Lateral plane: lean left θx, velocity along e_xc, CoP torque about −e_zc.
        ks, kl = self.k_sagittal, self.k_lateral
        v_sag, th_sag, dth_sag = dvx * s + dvz * c, kin.theta[m, 2], kin.theta_dot[m, 2]
        v_lat, th_lat, dth_lat = dvx * c - dvz * s, kin.theta[m, 0], kin.theta_dot[m, 0]
        f_sag = -(ks[0, 0] * v_sag + ks[0, 1] * th_sag + ks[0, 2] * dth_sag)
        f_lat = -(kl[0, 0] * v_lat + kl[0, 1] * th_lat + kl[0, 2] * dth_lat)
        tau_sag = -(ks[1, 0] * v_sag + ks[1, 1] * th_sag + ks[1, 2] * dth_sag)
        tau_lat = -(kl[1, 0] * v_lat + kl[1, 1] * th_lat + kl[1, 2] * dth_lat)
        tau_sag = np.minimum(np.maximum(tau_sag, -k.cop_front * f_n), k.cop_back * f_n)
        tau_lat = np.minimum(np.maximum(tau_lat, -k.cop_side * f_n), k.cop_side * f_n)
        fx = f_lat * c + f_sag * s
        fz = f_sag * c - f_lat * s
        mag = np.hypot(fx, fz)
        f_max = np.minimum(cfg.floor.friction * f_n, k.max_leg_force)
        scale = np.minimum(1.0, f_max / np.maximum(mag, 1e-12))
        if k.min_leg_force > 0.0:
            scale[mag < k.min_leg_force] = 0.0
        fx *= scale
        fz *= scale
        # Heading: damp the yaw rate; spring toward the AI's goal heading where it set one.
        tau_y = -k.yaw_kd * kin.omega[m, 1]
        goal = heading_goal[m]
        if not np.isnan(goal).all():
            tau_y += k.yaw_kp * np.nan_to_num(wrap_angle(goal + kin.theta[m, 1]))
        tau_y_max = cfg.floor.friction * k.yaw_torque_arm * f_n
        tau_y = np.minimum(np.maximum(tau_y, -tau_y_max), tau_y_max)
        # Friction force at the foot point, arm = −l e_yr from the centre of mass.
        rod = cfg.character.com_height
        ax, ay, az = -rod * kin.rot[m, 0, 1], -rod * kin.rot[m, 1, 1], -rod * kin.rot[m, 2, 1]
        force[m, 0] = fx
        force[m, 2] = fz
        torque[m, 0] = ay * fz + tau_sag * c - tau_lat * s
        torque[m, 1] = az * fx - ax * fz + tau_y
        torque[m, 2] = -ay * fx - tau_sag * s - tau_lat * c

    def _brake(self, kin, mask, force, torque) -> None:
        """PD braking while falling and lying: damp the slide and the spin, and once down,
        pull the tilt toward lying flat (π/2) so a fall ends face up or face down instead of
        rolling over the head or resting on a side."""
        k = self.cfg.controller
        vh = kin.v[mask] * np.array([1.0, 0.0, 1.0])
        force[mask] = _clamp_norm(-k.brake_kd * vh, k.max_leg_force)
        rot = kin.rot[mask]
        eyr = rot[:, :, 1]
        tilt = tilt_angle(rot)
        down = tilt > k.lying_tilt
        axis = np.cross(E_Y, eyr)
        axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-9)
        lie = np.where(down, k.lying_kp * (0.5 * np.pi - tilt), 0.0)[:, None] * axis
        # And roll about the body's long axis onto the nearer of face up and face down, as
        # the convex sides of §6.1 intend: a body lying on its side would never stand up.
        ezr = rot[:, :, 2]
        face = np.where(ezr[:, 1] >= 0.0, 1.0, -1.0)[:, None] * E_Y
        roll = np.where(down, k.lying_kp, 0.0)[:, None] * np.cross(ezr, face)
        kd = np.where(down, k.lying_kd, k.brake_rot_kd)[:, None]
        torque[mask] = lie + roll - kd * kin.omega[mask]

    def _stand(self, t, kin, mask, force, torque) -> None:
        k, ch = self.cfg.controller, self.cfg.character
        progress = np.clip((t - self.state_since[mask]) / k.stand_duration, 0.0, 1.0)
        s = progress * progress * (3.0 - 2.0 * progress)
        swing = quat.from_axis_angle(self.stand_axis[mask], self.stand_angle[mask] * (1.0 - s))
        target = quat.mul(swing, self.stand_twist[mask])
        err = quat.log(quat.mul(target, quat.conj(kin.quat[mask])))
        torque[mask] = k.stand_kp * err - k.stand_kd * kin.omega[mask]
        up_target = quat.rotate(swing, np.broadcast_to(E_Y, (len(s), 3)))
        p_target = self.stand_pivot[mask] + ch.com_height * up_target
        force[mask] = (
            self.weight * E_Y
            + k.stand_position_kp * (p_target - kin.r[mask])
            - k.stand_position_kd * kin.v[mask]
        )


def _clamp_norm(v: np.ndarray, limit: np.ndarray | float) -> np.ndarray:
    n = np.linalg.norm(v, axis=1)
    scale = np.minimum(1.0, np.asarray(limit) / np.maximum(n, 1e-12))
    return v * scale[:, None]

