"""Novint Falcon kinematics: the parallel arm of R. E. Stamper's thesis, with the geometry
constants libnifalcon uses (../shared/PROTOCOLS.md). Pure numpy, vectorised over points.

Frame (libnifalcon's): origin on the axis of the three motors, z out of the device toward
the user, y up, x to the user's right; metres. Three legs at phi_i = pi/2, -pi/6, -5pi/6,
each plus pi/12. In leg i's frame (u, v, w) a point p is

    pu = x cos phi + y sin phi - r,    pv = y cos phi - x sin phi - s,    pw = z,

the parallelogram's angle is theta3 = acos((pv + f) / b), and the motor angle theta1 solves

    (pu + c - a cos theta1)^2 + (pw - a sin theta1)^2 = (d + e + b sin theta3)^2,

a quadratic in tan(theta1 / 2) of which the Falcon uses the root with the minus sign.
Forward kinematics has no closed form: Newton-Raphson on that inverse, with the Jacobian
d theta1 / dp by implicit differentiation of the same equation. Forces map to joint torques
by tau = J^T F with J = dp/d theta1 = (d theta1/dp)^-1 (virtual work: tau . dtheta = F . dp).
"""

from __future__ import annotations

import math

import numpy as np

A, B, C, D, E, F_OFF, R, S = 0.060, 0.1025, 0.01443, 0.01125, 0.01125, -0.025, 0.040, -0.02309
PHI = np.array([math.pi / 2, -math.pi / 6, -5 * math.pi / 6]) + math.pi / 12
_COS, _SIN = np.cos(PHI), np.sin(PHI)
# encoder counts -> degrees: shaft 0.01425 m, 320 slots x 4 edges, arm pulley 0.110 m, +35 deg
DEG_PER_COUNT = (0.01425 * math.pi / (320 * 4)) / (math.pi * 0.110 / 360)
THETA_OFFSET_DEG = 35.0
START = np.array([0.0, 0.0, 0.08])  # libnifalcon's first Newton guess
MAX_STEP = 0.01  # m, longest Newton step
TORQUE_TO_COMMAND = -10_000.0


def _quiet() -> np.errstate:
    """Unreachable positions give NaN angles on purpose: no warnings (once per call)."""
    return np.errstate(invalid="ignore", divide="ignore")


def encoder_to_angle(enc: np.ndarray) -> np.ndarray:
    """Motor angles theta1 (rad) of encoder counts."""
    return np.radians(np.asarray(enc, float) * DEG_PER_COUNT + THETA_OFFSET_DEG)


def angle_to_encoder(theta: np.ndarray) -> np.ndarray:
    """Encoder counts (float; the device reports them rounded) of motor angles (rad)."""
    return (np.degrees(np.asarray(theta, float)) - THETA_OFFSET_DEG) / DEG_PER_COUNT


def _legs(p: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per-leg terms shared by the inverse and its Jacobian: pu, pv, pw, cos/sin theta3 and
    the parallelogram reach ell = d + e + b sin theta3 (NaN where unreachable)."""
    x, y, z = p[..., 0:1], p[..., 1:2], p[..., 2:3]
    pu = x * _COS + y * _SIN - R
    pv = y * _COS - x * _SIN - S
    pw = z  # (..., 1): broadcasts against the legs
    cos3 = (pv + F_OFF) / B
    sin3 = np.sqrt(1.0 - cos3 * cos3)
    return pu, pv, pw, cos3, sin3, D + E + B * sin3


def _theta(legs: tuple[np.ndarray, ...]) -> np.ndarray:
    pu, _, pw, _, _, ell = legs
    uc = pu + C
    k = uc * uc + pw * pw + A * A - ell * ell
    l0, l1, l2 = k - 2 * A * uc, -4 * A * pw, k + 2 * A * uc
    return 2 * np.arctan((-l1 - np.sqrt(l1 * l1 - 4 * l0 * l2)) / (2 * l2))


def _jacobian(legs: tuple[np.ndarray, ...], theta: np.ndarray) -> np.ndarray:
    pu, _, pw, cos3, sin3, ell = legs
    ct, st = np.cos(theta), np.sin(theta)
    d_theta = 2 * A * ((pu + C) * st - pw * ct)  # dF/dtheta1 of the leg equation F = 0
    gu = -2 * (pu + C - A * ct) / d_theta
    gv = -2 * ell * cos3 / (sin3 * d_theta)
    gw = -2 * (pw - A * st) / d_theta
    return np.stack([gu * _COS - gv * _SIN, gu * _SIN + gv * _COS, gw], axis=-1)


def inverse(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Motor angles theta1 (..., 3) of end-effector positions p (..., 3), and where the
    position is reachable (False: NaN angles)."""
    with _quiet():
        theta = _theta(_legs(np.asarray(p, float)))
    return theta, np.all(np.isfinite(theta), axis=-1)


def angle_jacobian(p: np.ndarray) -> np.ndarray:
    """d theta1 / dp (..., 3, 3): row i = leg i, columns x, y, z."""
    with _quiet():
        legs = _legs(np.asarray(p, float))
        return _jacobian(legs, _theta(legs))


def forward(theta: np.ndarray, guess: np.ndarray | None = None, *, tol: float = 1e-10,
            max_iter: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """End-effector positions of motor angles (..., 3) by Newton-Raphson on :func:`inverse`
    from ``guess`` (default libnifalcon's (0, 0, 0.08)); returns (positions, converged:
    max angle error <= tol rad). Steps are at most 1 cm; a step that leaves the reachable
    set or does not reduce the error is halved, up to 12 times."""
    with _quiet():
        return _newton(np.asarray(theta, float), guess, tol, max_iter)


def _newton(theta: np.ndarray, guess: np.ndarray | None, tol: float, max_iter: int
            ) -> tuple[np.ndarray, np.ndarray]:
    p = np.broadcast_to(START if guess is None else np.asarray(guess, float),
                        theta.shape).copy()
    legs = _legs(p)
    th = _theta(legs)
    err = theta - th
    norm = np.max(np.abs(err), axis=-1)
    norm = np.where(np.isfinite(norm), norm, np.inf)
    for _ in range(max_iter):
        todo = norm > tol
        if not todo.any():
            break
        jac = _jacobian(legs, th)
        ok = np.all(np.isfinite(jac), axis=(-1, -2)) & todo
        jac = np.where(ok[..., None, None], jac, np.eye(3))
        step = np.linalg.solve(jac, np.where(ok[..., None], err, 0.0)[..., None])[..., 0]
        # a trust region: Newton steps near the workspace edge overshoot into singular poses
        scale = np.minimum(1.0, MAX_STEP / np.maximum(np.linalg.norm(step, axis=-1), 1e-300))
        for _ in range(12):
            trial = p + scale[..., None] * step
            legs_t = _legs(trial)
            th_t = _theta(legs_t)
            err_t = theta - th_t
            norm_t = np.max(np.abs(err_t), axis=-1)
            better = (norm_t < norm) | ~ok  # NaN compares False: unreachable is not better
            if better.all():
                break
            scale = np.where(better, scale, scale * 0.5)
        accept = ok & (norm_t < norm)
        if not accept.any():
            break
        if accept.all():
            p, legs, th, err, norm = trial, legs_t, th_t, err_t, norm_t
        else:
            a3 = accept[..., None]
            p = np.where(a3, trial, p)
            legs = tuple(np.where(a3, lt, lo) for lt, lo in zip(legs_t, legs, strict=True))
            th = np.where(a3, th_t, th)
            err = np.where(a3, err_t, err)
            norm = np.where(accept, norm_t, norm)
    return p, norm <= tol


def joint_torques(p: np.ndarray, force: np.ndarray) -> np.ndarray:
    """tau = J^T F for forces (..., 3) at positions (..., 3), J = dp/dtheta1: with
    J = (dtheta/dp)^-1 that is the solution of (dtheta/dp)^T tau = F."""
    jac_t = np.swapaxes(angle_jacobian(p), -1, -2)
    return np.linalg.solve(jac_t, np.asarray(force, float)[..., None])[..., 0]


def motor_commands(p: np.ndarray, force: np.ndarray, max_torque: float = 30.0) -> np.ndarray:
    """int16 motor commands for a force at a position: tau = J^T F scaled down (all three
    together, so the force keeps its direction) until max |tau| <= max_torque and the
    command -10000 tau fits int16."""
    tau = joint_torques(p, force)
    limit = min(max_torque, 32767.0 / abs(TORQUE_TO_COMMAND))
    biggest = np.max(np.abs(tau), axis=-1, keepdims=True)
    tau = np.where(biggest > limit, tau * (limit / np.maximum(biggest, 1e-300)), tau)
    return np.round(TORQUE_TO_COMMAND * tau).astype(np.int16)
