"""The character controller of paper §4.2, vectorised over N characters.

Upright, each character keeps §4.2's structure: the floor reaction is a friction force f_F at
the virtual foot and a torque τ = (β − α) × f_N that moves MuJoCo's normal force f_N from the
body's contact point α to the centre of pressure β, with β within the reachable range of the
legs and |f_F| ≤ min(μ f_N, max_leg_force). f_N and α are measured
from MuJoCo's contacts every step. The law that picks f_F and β is a capture-point stepping
law on the linear inverted pendulum (Pratt et al. 2006; Koolen et al. 2012), aware of its
limits:

- The trunk first. f_F is what keeps the lean (e_yr's horizontal part) on a PD path back to
  upright given β: with the torque about the centre of mass of the reaction at β,
  f_F = (I (kp lean + kd lean') + f_N (r − β)) / l. With no lean error this is the
  pendulum's own force, pointing from β to the centre of mass.
- Then the velocity, through β. The centre of mass then moves as a linear inverted pendulum,
  r'' = ω² (r − β) (+ the trunk's share), ω = √(g/l); it stops where β sits on its capture
  point ξ = r + (v − v₀)/ω (+ the lean's and its rate's share of the future trunk force).
- β lies in the stance foot's region, an ellipse of the feet (cop_front, cop_back, cop_side in
  the heading frame S_c), not a per-axis box. When ξ leaves it the character steps: the swing
  takes step_time, and the foot lands on the capture point of that moment, within the legs'
  reach around the point under the centre of mass (another ellipse: step_front, step_back,
  step_side). So it walks quickly in the direction of the push and stops, as §6 describes.
- And it knows when it cannot: when a step lands short of ξ by more than further steps can
  make up (the N-step capture region, d∞ = cop + reach e^(−ωT) / (1 − e^(−ωT))), or the body
  has left its stance foot beyond the legs' reach, the character is lost and falls.

Heading (θy) is not braked beyond the stance's torsional friction: a single foot's pivot,
|τ_y| ≤ μ f_N yaw_torque_arm, so an off-centre push visibly turns it. The AI's heading goal
only asks for a slow turn (heading_gain, turn_rate), and only once the character has stopped
stepping. While upright the character's geoms are frictionless (MuJoCo's friction would fight
f_F); once it falls they get the floor's friction back, so it slides, stops and lies like a
body.

The state machine (the paper's Figure 3, whose drawing is missing from the text, designed
from §4.2 and §6.1):

    upright ──tilt > fall_tilt, or lost──▶ falling ──lying and at rest──▶ fallen
       ▲        ◀──tilt < recover_tilt, slow──┘                      │ AI: B = stand_up
       └──── path done, tilt < upright_tilt ◀── standing_up ◀────────┘
                                       AI gives up (sideways, sliding) ──▶ fallen

Falling and fallen use only the PD braking of §4.2 (of the horizontal velocity and of the
spin) and the contacts: how the body lands comes from its shape in sim/model.py. Standing up
tracks a smooth path that rotates the body about its feet back to upright.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common import rotations as quat
from sim.config import SimConfig
from sim.kernels import (
    KIN_ALPHA,
    KIN_EXC,
    KIN_EZC,
    KIN_FN,
    KIN_HEADING,
    KIN_OMEGA,
    KIN_QUAT,
    KIN_R,
    KIN_ROT,
    KIN_THETA,
    KIN_THETA_DOT,
    KIN_V,
)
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
_EDGE = 1.0 + 1e-6  # beyond an ellipse's edge (a foot placed on it stays inside)


@dataclass(frozen=True)
class CaptureGains:
    """The linear inverted pendulum's constants for the capture point, from the config."""

    omega: float  # √(g/l), 1/s
    inertia: float  # about a horizontal axis through the centre of mass, kg m²
    lean: float  # m of capture point per unit of lean (sin of the tilt)
    lean_rate: float  # m per unit of lean rate (1/s)
    steps_gain: float  # e^(−ωT) / (1 − e^(−ωT)): the reach that more steps of time T add


def capture_gains(cfg: SimConfig) -> CaptureGains:
    """ξ = r + v/ω + lean·λ + lean_rate·λ', where the λ terms are the trunk PD's future share
    of the centre of mass's motion: with r'' = ω²(r − β) + u, u = I (kp λ + kd λ') / (M l)
    and λ on its PD path, ξ adds ∫ e^(−ωs) u(s) ds / ω (a Laplace transform at s = ω)."""
    ch, k = cfg.character, cfg.controller
    m, rod = ch.mass, ch.com_height
    inertia = 0.5 * (ch.inertia[0] + ch.inertia[2])
    w = math.sqrt(cfg.world.gravity / rod) if cfg.world.gravity > 0 else 1e-6
    kp, kd = k.trunk_kp, k.trunk_kd
    den = w * w + kd * w + kp
    e = math.exp(-w * k.step_time)
    return CaptureGains(
        omega=w,
        inertia=inertia,
        lean=inertia * kp / (m * rod * den),
        lean_rate=inertia * (kp + kd * w) / (m * rod * w * den),
        steps_gain=e / (1.0 - e),
    )


class Kinematics:
    """What the controller reads of each character this step (world frame): views of the
    world's physics reading ``buf`` (N, KIN_WIDTH), one row per character in the layout of
    sim.kernels, filled after every physics step by numpy (the reference) or compiled."""

    def __init__(self, buf: np.ndarray) -> None:
        n = len(buf)
        self.buf = buf
        self.r = buf[:, KIN_R:KIN_R + 3]
        self.v = buf[:, KIN_V:KIN_V + 3]
        self.quat = buf[:, KIN_QUAT:KIN_QUAT + 4]
        self.rot = buf[:, KIN_ROT:KIN_ROT + 9].reshape(n, 3, 3)
        self.omega = buf[:, KIN_OMEGA:KIN_OMEGA + 3]
        self.heading = buf[:, KIN_HEADING:KIN_HEADING + 2]  # e_zc's (x, z)
        self.theta = buf[:, KIN_THETA:KIN_THETA + 3]
        self.theta_dot = buf[:, KIN_THETA_DOT:KIN_THETA_DOT + 3]
        self.exc = buf[:, KIN_EXC:KIN_EXC + 3]
        self.ezc = buf[:, KIN_EZC:KIN_EZC + 3]
        self.support = Support(buf[:, KIN_FN], buf[:, KIN_ALPHA:KIN_ALPHA + 3])


@dataclass
class Support:
    """The floor's normal force on each character, measured from MuJoCo's contacts."""

    normal: np.ndarray  # (N,) f_N, N (0 in the air)
    point: np.ndarray  # (N, 3) α: where it acts (the force-weighted contact point)


class Controller:
    """Per-character control state and the wrench law; one instance drives all N characters."""

    def __init__(self, cfg: SimConfig, n: int) -> None:
        self.cfg = cfg
        self.n = n
        self.gains = capture_gains(cfg)
        k = cfg.controller
        self._trunk_p = self.gains.inertia * k.trunk_kp  # the lean's PD as torques
        self._trunk_d = self.gains.inertia * k.trunk_kd
        self._cos_fall = math.cos(k.fall_tilt)
        # Ellipses (front, back, side): the stance foot's CoP region, a step's reach, and what
        # more steps can add to it (the N-step capture region d∞ = cop + reach q).
        cop = np.array([k.cop_front, k.cop_back, k.cop_side])
        reach = np.array([k.step_front, k.step_back, k.step_side])
        self._axes = np.stack((cop, reach))
        self._landing_axes = np.stack((reach, (1.0 + self.gains.steps_gain) * reach + cop))
        self.state = np.full(n, UPRIGHT, dtype=np.int64)
        self.state_since = np.zeros(n)
        self._all_upright = True
        self._no_change = np.zeros(n, dtype=bool)
        self.weight = cfg.character.mass * cfg.world.gravity
        # Stepping: the stance foot (world x, z), when the swing in progress lands (inf:
        # none), and whether the capture point is beyond what steps can catch.
        self.foot = np.zeros((n, 2))
        self.swing_end = np.full(n, np.inf)
        self.lost = np.zeros(n, dtype=bool)
        self.cop = np.zeros((n, 2))  # β of the last step (world x, z): where the floor pushed
        # Standing-up path: start swing (axis, angle), heading twist, foot pivot.
        self.stand_axis = np.zeros((n, 3))
        self.stand_angle = np.zeros(n)
        self.stand_twist = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        self.stand_pivot = np.zeros((n, 3))

    @property
    def all_upright(self) -> bool:
        return self._all_upright

    def foot_point(self, kin: Kinematics) -> np.ndarray:
        """The soles' point, along −e_yr from the centre of mass: what standing up pivots on."""
        return kin.r - self.cfg.character.com_height * kin.rot[:, :, 1]

    def plant_feet(self, mask: np.ndarray, kin: Kinematics) -> None:
        """Stand the masked characters on a foot under their centre of mass, not stepping."""
        self.foot[mask] = kin.r[mask][:, ::2]
        self.cop[mask] = self.foot[mask]
        self.swing_end[mask] = np.inf
        self.lost[mask] = False

    def update_states(self, t: float, kin: Kinematics, behavior: np.ndarray) -> np.ndarray:
        """Advance the state machine; returns the mask of characters whose state changed."""
        k = self.cfg.controller
        if (self._all_upright and not np.count_nonzero(kin.rot[:, 1, 1] < self._cos_fall)
                and not np.count_nonzero(self.lost)):
            return self._no_change
        tilt = tilt_angle(kin.rot)
        speed = np.linalg.norm(kin.v, axis=1)
        rate = np.linalg.norm(kin.omega, axis=1)
        at_rest = (speed < k.rest_speed) & (rate < k.rest_rate)
        s = self.state
        new = s.copy()
        new[(s == UPRIGHT) & ((tilt > k.fall_tilt) | self.lost)] = FALLING
        new[(s == FALLING) & (tilt < k.recover_tilt) & at_rest] = UPRIGHT
        new[(s == FALLING) & (tilt > k.lying_tilt) & at_rest] = FALLEN
        new[(s == FALLEN) & (tilt < k.recover_tilt) & at_rest] = UPRIGHT
        new[(s == FALLEN) & (behavior == STAND_UP)] = STANDING_UP
        progress = (t - self.state_since) / k.stand_duration
        done = (progress >= 1.0) & (tilt < k.upright_tilt) & (rate < k.rest_rate)
        new[(s == STANDING_UP) & done] = UPRIGHT
        new[(s == STANDING_UP) & (behavior == WALK_AND_FALL)] = FALLEN
        changed = new != s
        if np.count_nonzero(changed):
            starting = changed & (new == STANDING_UP)
            if np.count_nonzero(starting):
                self._plan_standing(starting, kin)
            self.lost[changed] = False
            up_again = changed & (new == UPRIGHT)
            if np.count_nonzero(up_again):
                self.plant_feet(up_again, kin)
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
        v_target: np.ndarray | None,
        heading_goal: np.ndarray | None,
        support: Support,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Force and torque (N, 3) about each centre of mass, world frame, for this step.
        ``v_target`` and ``heading_goal`` are None where the AI set no goals."""
        force = np.zeros((self.n, 3))
        torque = np.zeros((self.n, 3))
        if self._all_upright:
            self._balance(t, kin, v_target, heading_goal, support, slice(None), force, torque)
            return force, torque
        s = self.state
        up = s == UPRIGHT
        if np.count_nonzero(up):
            self._balance(t, kin, v_target, heading_goal, support, up, force, torque)
        braking = (s == FALLING) | (s == FALLEN)
        if np.count_nonzero(braking):
            self._brake(kin, braking, force, torque)
        standing = s == STANDING_UP
        if np.count_nonzero(standing):
            self._stand(t, kin, standing, force, torque)
        return force, torque

    def _balance(self, t, kin, v_target, heading_goal, support, mask, force, torque) -> None:
        """The upright law (see the module docstring). It runs for every character at 1 kHz,
        where numpy's per-call overhead, not arithmetic, is its cost: horizontal vectors are
        (N, 2) views of world (x, z), and the two ellipse tests run as one."""
        cfg, k, g = self.cfg, self.cfg.controller, self.gains
        m = mask
        r, w, rot = kin.r[m], kin.omega[m], kin.rot[m]
        f_n, alpha = support.normal[m], support.point[m]
        heading = kin.heading[m]
        r_h, lean = r[:, ::2], rot[:, ::2, 1]  # e_yr's horizontal part
        lean_rate = np.empty_like(lean)  # (ω × e_yr)'s
        lean_rate[:, 0] = w[:, 1] * rot[:, 2, 1] - w[:, 2] * rot[:, 1, 1]
        lean_rate[:, 1] = w[:, 0] * rot[:, 1, 1] - w[:, 1] * rot[:, 0, 1]
        v_h = kin.v[m][:, ::2] if v_target is None else kin.v[m][:, ::2] - v_target[m][:, ::2]
        xi = r_h + v_h * (1.0 / g.omega) + g.lean * lean + g.lean_rate * lean_rate
        # Stepping: a swing starts when ξ leaves the stance foot's region and lands on ξ; if
        # the body leaves its stance foot beyond the legs' reach, the swing lands now, and
        # with none in the air it is lost.
        foot, swing_end = self.foot[m], self.swing_end[m]
        offsets = np.empty((2, *foot.shape))
        np.subtract(xi, foot, out=offsets[0])
        np.subtract(foot, r_h, out=offsets[1])
        n_cop, n_left = _ellipse_norm(offsets, heading, self._axes)
        left = n_left > _EDGE
        swinging = swing_end < np.inf
        lost = left & ~swinging
        landing = swinging & ((swing_end <= t) | left)
        if np.count_nonzero(landing):
            to_xi = xi[landing] - r_h[landing]
            reach, short = _ellipse_norm(np.broadcast_to(to_xi, (2, *to_xi.shape)),
                                         heading[landing], self._landing_axes)
            foot[landing] = r_h[landing] + to_xi / np.maximum(reach, 1.0)[:, None]
            swing_end[landing] = np.inf
            # Landing farther short of ξ than more steps can make up: lost.
            lost[landing] = short > 1.0
            np.subtract(xi, foot, out=offsets[0])
            n_cop = _ellipse_norm(offsets[:1], heading, self._axes[:1])[0]
        swing_end[(n_cop > 1.0) & (swing_end == np.inf)] = t + k.step_time
        beta = foot + offsets[0] / np.maximum(n_cop, 1.0)[:, None]
        arm = beta - r_h
        # The trunk's PD path fixes f_F given β: the reaction at β with this f_F turns the
        # lean by −(kp lean + kd lean'); with none, f_F points from β to the centre of mass.
        f = ((self._trunk_p * lean + self._trunk_d * lean_rate - f_n[:, None] * arm)
             / (r[:, 1:2] - alpha[:, 1:2]))  # over l, the centre of mass above α
        mag = np.hypot(f[:, 0], f[:, 1])
        scale = np.minimum(np.minimum(cfg.floor.friction * f_n, k.max_leg_force)
                           / np.maximum(mag, 1e-12), 1.0)
        if k.min_leg_force > 0.0:
            scale[mag < k.min_leg_force] = 0.0
        f *= scale[:, None]
        # Heading: the stance's torsional friction brakes the yaw rate; once it has stopped
        # stepping, a slow turn toward the AI's goal heading where it set one.
        w_y = w[:, 1]
        if heading_goal is not None:
            err = np.nan_to_num(wrap_angle(heading_goal[m] + kin.theta[m, 1]))
            turn = np.clip(k.heading_gain * err, -k.turn_rate, k.turn_rate)
            w_y = w_y - np.where((swing_end == np.inf) & (n_cop <= 1.0), turn, 0.0)
        tau_y_max = (cfg.floor.friction * k.yaw_torque_arm) * f_n
        tau_y = np.maximum(np.minimum(-k.yaw_kd * w_y, tau_y_max), -tau_y_max)
        # f_F at the virtual foot β on the floor (arm: β − r across, α_y − r_y down), and
        # τ = (β − α) × f_N ŷ moving MuJoCo's normal force from α to β. Pointing from β to the
        # centre of mass, f_F adds no turn about the vertical: heading is the pushes' and the
        # torsional friction's.
        down = alpha[:, 1] - r[:, 1]
        shift = (beta - alpha[:, ::2]) * f_n[:, None]
        force[m, ::2] = f
        torque[m, 0] = down * f[:, 1] - shift[:, 1]
        torque[m, 1] = arm[:, 1] * f[:, 0] - arm[:, 0] * f[:, 1] + tau_y
        torque[m, 2] = shift[:, 0] - down * f[:, 0]
        if isinstance(m, slice):  # views of the whole arrays: foot, swing_end written already
            self.lost = lost
            self.cop = beta
        else:
            self.foot[m], self.swing_end[m] = foot, swing_end
            self.lost[m] = lost
            self.cop[m] = beta

    def _brake(self, kin, mask, force, torque) -> None:
        """PD braking while falling and lying (§4.2): damp the slide and the spin, the spin
        harder once down (tilt beyond lying_tilt) so that it settles instead of rocking on its
        convex back. Nothing else acts: the contacts and the body's shape decide how it lands."""
        k = self.cfg.controller
        vh = kin.v[mask] * np.array([1.0, 0.0, 1.0])
        force[mask] = _clamp_norm(-k.brake_kd * vh, k.max_leg_force)
        down = tilt_angle(kin.rot[mask]) > k.lying_tilt
        torque[mask] = -np.where(down, k.lying_kd, k.brake_rot_kd)[:, None] * kin.omega[mask]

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


def _ellipse_norm(d: np.ndarray, heading: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """How far horizontal offsets ``d`` (K, N, 2) reach into K ellipses of the heading frame
    (``axes`` (K, 3): semi-axes front and back along e_zc = ``heading`` (N, 2), and to the
    side along e_xc): (K, N), 1 on an edge."""
    fwd = d[..., 0] * heading[:, 0] + d[..., 1] * heading[:, 1]
    lat = d[..., 0] * heading[:, 1] - d[..., 1] * heading[:, 0]
    a = np.where(fwd > 0.0, axes[:, :1], axes[:, 1:2])
    return np.sqrt((fwd / a) ** 2 + (lat / axes[:, 2:]) ** 2)


def _clamp_norm(v: np.ndarray, limit: np.ndarray | float) -> np.ndarray:
    n = np.linalg.norm(v, axis=1)
    scale = np.minimum(1.0, np.asarray(limit) / np.maximum(n, 1e-12))
    return v * scale[:, None]

