"""The world's step outside MuJoCo, compiled: the controller, its state machine, the AI, the
external forces and the reading of the physics, as numba kernels over the characters.

At one character the numpy law of sim/controller.py and sim/ai.py costs ~100 small-array
calls a step, 20 times MuJoCo's own step; here each step is two kernel calls (:func:`control`
before ``mj_step``, :func:`read_physics` after) that loop over the characters in place, on
the same arrays the numpy law keeps. The numpy law stays the reference
(``World(reference=True)``): these kernels are its line-by-line port, every sum in the same
order, so the two agree to the last bit wherever they use only + - * / sqrt; numpy's SIMD
``arcsin``, ``arccos``, ``arctan2`` and ``hypot`` differ from the C library's used here in the
last bit for a few percent of arguments (tests/sim/test_kernels.py holds them together step by
step on the Figure 9 pushes).

Compiled on first use and cached on disk beside this file (numba's ``cache=True``): the first
world of a fresh checkout waits for the compiler once (seconds), later processes load the
cache. Everything the kernels read as a constant is defined in this file, so that an edit
anywhere else cannot leave a stale cache behind.
"""

from __future__ import annotations

import math
import os
import pickle
import subprocess
import sys
import tempfile
from typing import Any

import numba
import numpy as np
from numba import njit


def _probe() -> None:  # a function of this file: where numba would cache this file's kernels
    pass


def _ensure_cache_dir() -> None:
    """numba caches beside this file (``__pycache__``) or, where that cannot be written (an
    install in a read-only site-packages), in the user's cache directory; with neither (a
    user without a writable home) ``cache=True`` fails at import. Then the cache goes to a
    directory of this user's in the temporary directory: importing never fails."""
    try:
        njit(cache=True)(_probe)
    except RuntimeError:
        numba.config.CACHE_DIR = os.path.join(tempfile.gettempdir(),
                                              f"interact-numba-cache-{os.getuid()}")


_ensure_cache_dir()


def compile_for(kernel: Any, args: tuple, strided: tuple[int, ...] = ()) -> None:
    """Compile ``kernel`` for the types of ``args`` (or load it from the disk cache) without
    calling it, and for the same with the arrays at ``strided`` strided (a view whose layout
    numba types by its length: contiguous at 0 or 1 rows). A world does so when it is built,
    so that no step (no live tick) waits for the compiler (seconds) or the cache (ms).

    What the cache lacks is compiled in a child process first, then loaded from the cache
    here: compiling leaves ~60 MB of the compiler's objects behind in the process that ran
    it (a replay peaked at 245 MB on a cold cache, 190 MB on a warm one), loading does not."""
    types = tuple(numba.typeof(a) for a in args)
    sigs = [types]
    if strided:
        sigs.append(tuple(t.copy(layout="A") if i in strided else t
                          for i, t in enumerate(types)))
    missing = [s for s in sigs if not _on_disk(kernel, s)]
    if missing:
        _compile_in_child(kernel, missing)
    for sig in sigs:
        kernel.compile(sig)


def _on_disk(kernel: Any, sig: tuple) -> bool:
    """Whether numba's disk cache holds ``kernel`` for ``sig`` (its index, read as
    ``Dispatcher.compile`` reads it before compiling). An unknown numba that lacks these
    internals reads as "yes": the kernel is then compiled here, as numba always would."""
    try:
        cache = kernel._cache
        key = cache._index_key(sig, kernel.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except AttributeError:
        return True


def _compile_in_child(kernel: Any, sigs: list[tuple]) -> None:
    """Compile ``kernel`` for ``sigs`` in a child Python that writes them to the disk cache
    (the same directory as this process's) and exits. If it fails, nothing is lost: the
    caller compiles in-process as before."""
    request = pickle.dumps((sys.path, kernel.__module__, kernel.__name__, sigs))
    env = dict(os.environ)
    if numba.config.CACHE_DIR:
        env["NUMBA_CACHE_DIR"] = numba.config.CACHE_DIR
    code = ("import pickle, sys\n"
            "path, module, name, sigs = pickle.load(sys.stdin.buffer)\n"
            "sys.path[:] = path\n"
            "import importlib\n"
            "kernel = getattr(importlib.import_module(module), name)\n"
            "for sig in sigs:\n"
            "    kernel.compile(sig)\n")
    try:
        subprocess.run([sys.executable, "-c", code], input=request, env=env, timeout=900,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    except (OSError, subprocess.SubprocessError):
        pass


# -- the physics reading: one row per character, refreshed after every physics step ----------------
# (sim.controller.Kinematics and Support are views of it)
KIN_R, KIN_V, KIN_QUAT, KIN_ROT, KIN_OMEGA = 0, 3, 6, 10, 19  # r, ṙ, orientation (w x y z),
KIN_HEADING, KIN_THETA, KIN_THETA_DOT = 22, 24, 27  # its matrix (row-major), world ω; e_zc (x, z)
KIN_EXC, KIN_EZC = 30, 33  # the heading frame's axes
KIN_FN, KIN_ALPHA = 36, 37  # the floor's normal force f_N and its point α
KIN_WIDTH = 40

# -- the impact table (sim.world._ImpactTable): one row per scheduled impact -----------------------
IMP_START, IMP_END, IMP_ID, IMP_POINT, IMP_FORCE_C, IMP_FORCE_W = 0, 1, 2, 3, 6, 9
IMP_WIDTH = 12

# -- controller states and behaviours (sim.state's) ------------------------------------------------
UPRIGHT, FALLING, FALLEN, STANDING_UP = 0, 1, 2, 3
WALK_AND_FALL, STAND_UP = 0, 1

# -- what control() returns ------------------------------------------------------------------------
CHANGED, ALL_UPRIGHT = 1, 2

_EDGE = 1.0 + 1e-6  # as sim.controller's

# -- the parameter vector: the settings and the constants derived from them ------------------------
_PARAMS = (
    "dt", "com_height", "mass_g", "mu", "inv_omega", "lean", "lean_rate", "trunk_p", "trunk_d",
    "cos_fall", "fall_tilt", "recover_tilt", "lying_tilt", "upright_tilt", "rest_speed",
    "rest_rate", "stand_duration", "step_time", "max_leg_force", "min_leg_force", "yaw_kd",
    "yaw_limit", "heading_gain", "turn_rate", "brake_kd", "brake_rot_kd", "lying_kd",
    "stand_kp", "stand_kd", "stand_position_kp", "stand_position_kd",
    "cop_front", "cop_back", "cop_side", "reach_front", "reach_back", "reach_side",
    "far_front", "far_back", "far_side",
    "fallen_wait", "side_tilt", "slide_speed", "slide_distance", "walk_speed", "walk_gain",
    "arrive_radius",
)
(P_DT, P_COM, P_WEIGHT, P_MU, P_INV_OMEGA, P_LEAN, P_LEAN_RATE, P_TRUNK_P, P_TRUNK_D,
 P_COS_FALL, P_FALL_TILT, P_RECOVER_TILT, P_LYING_TILT, P_UPRIGHT_TILT, P_REST_SPEED,
 P_REST_RATE, P_STAND_DURATION, P_STEP_TIME, P_MAX_LEG, P_MIN_LEG, P_YAW_KD, P_YAW_LIMIT,
 P_HEADING_GAIN, P_TURN_RATE, P_BRAKE_KD, P_BRAKE_ROT_KD, P_LYING_KD, P_STAND_KP, P_STAND_KD,
 P_STAND_POS_KP, P_STAND_POS_KD, P_COP, _P_COP_BACK, _P_COP_SIDE, P_REACH, _P_REACH_BACK,
 _P_REACH_SIDE, P_FAR, _P_FAR_BACK, _P_FAR_SIDE, P_FALLEN_WAIT, P_SIDE_TILT, P_SLIDE_SPEED,
 P_SLIDE_DISTANCE, P_WALK_SPEED, P_WALK_GAIN, P_ARRIVE) = range(len(_PARAMS))


def params(cfg: Any, controller: Any) -> np.ndarray:
    """The kernels' parameter vector for a world of ``cfg`` driven by ``controller``
    (a sim.controller.Controller): each value worked out as the numpy law works it out."""
    k, a, g = cfg.controller, cfg.ai, controller.gains
    axes, landing = controller._axes, controller._landing_axes
    values = dict(
        dt=cfg.world.dt, com_height=cfg.character.com_height, mass_g=controller.weight,
        mu=cfg.floor.friction, inv_omega=1.0 / g.omega, lean=g.lean, lean_rate=g.lean_rate,
        trunk_p=controller._trunk_p, trunk_d=controller._trunk_d,
        cos_fall=controller._cos_fall, fall_tilt=k.fall_tilt, recover_tilt=k.recover_tilt,
        lying_tilt=k.lying_tilt, upright_tilt=k.upright_tilt, rest_speed=k.rest_speed,
        rest_rate=k.rest_rate, stand_duration=k.stand_duration, step_time=k.step_time,
        max_leg_force=k.max_leg_force, min_leg_force=k.min_leg_force, yaw_kd=k.yaw_kd,
        yaw_limit=cfg.floor.friction * k.yaw_torque_arm, heading_gain=k.heading_gain,
        turn_rate=k.turn_rate, brake_kd=k.brake_kd, brake_rot_kd=k.brake_rot_kd,
        lying_kd=k.lying_kd, stand_kp=k.stand_kp, stand_kd=k.stand_kd,
        stand_position_kp=k.stand_position_kp, stand_position_kd=k.stand_position_kd,
        cop_front=axes[0, 0], cop_back=axes[0, 1], cop_side=axes[0, 2],
        reach_front=axes[1, 0], reach_back=axes[1, 1], reach_side=axes[1, 2],
        far_front=landing[1, 0], far_back=landing[1, 1], far_side=landing[1, 2],
        fallen_wait=a.fallen_wait, side_tilt=a.give_up_side_tilt,
        slide_speed=a.give_up_slide_speed, slide_distance=a.give_up_slide_distance,
        walk_speed=a.walk_speed, walk_gain=a.walk_gain, arrive_radius=a.arrive_radius)
    return np.array([float(values[name]) for name in _PARAMS])


# -- scalar helpers (numpy's semantics, the reference's order of operations) -----------------------
@njit(cache=True)
def _clip1(x: float) -> float:
    return min(max(x, -1.0), 1.0)


@njit(cache=True)
def _wrap(a: float) -> float:
    """sim.state.wrap_angle: π − (π − a) mod 2π (Python's float modulo is numpy's)."""
    return np.pi - (np.pi - a) % (2.0 * np.pi)


@njit(cache=True)
def _norm3(x: float, y: float, z: float) -> float:
    return math.sqrt(x * x + y * y + z * z)


@njit(cache=True)
def _ellipse(dx: float, dz: float, hx: float, hz: float, p: np.ndarray, at: int) -> float:
    """sim.controller._ellipse_norm for one offset and the ellipse p[at: at + 3]."""
    fwd = dx * hx + dz * hz
    lat = dx * hz - dz * hx
    a = p[at] if fwd > 0.0 else p[at + 1]
    u, v = fwd / a, lat / p[at + 2]
    return math.sqrt(u * u + v * v)


@njit(cache=True)
def _qmul(a0, a1, a2, a3, b0, b1, b2, b3):
    """common.rotations.mul."""
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@njit(cache=True)
def _qlog(q):
    """common.rotations.log of the quaternion ``q`` (a tuple)."""
    q0, q1, q2, q3 = q
    if q0 < 0.0:
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    s = _norm3(q1, q2, q3)
    k = 2.0 if s < 1e-9 else 2.0 * math.atan2(s, q0) / s
    return q1 * k, q2 * k, q3 * k


# -- the physics reading ---------------------------------------------------------------------------
@njit(cache=True)
def read_physics(xpos, xquat, xmat, qvel, geom, pos, efc_adr, efc_force, geom_owner, floor,
                 com_height, warnings, out) -> bool:
    """Fill ``out`` (N, KIN_WIDTH) from MuJoCo's arrays after a step: the kinematics
    (World._read_kinematics, sim.state.heading_vector and rigid_body_angles) and the floor's
    support (World.support: the contacts ``geom``, ``pos``, ``efc_adr`` with ``efc_force``).
    Returns whether MuJoCo warned (``warnings``: its counters)."""
    n = out.shape[0]
    for i in range(n):
        o = out[i]
        for a in range(3):
            o[KIN_R + a] = xpos[i, a]
            o[KIN_V + a] = qvel[i, a]
        for a in range(4):
            o[KIN_QUAT + a] = xquat[i, a]
        for a in range(3):
            for b in range(3):
                o[KIN_ROT + 3 * a + b] = xmat[i, a, b]
            o[KIN_OMEGA + a] = (xmat[i, a, 0] * qvel[i, 3] + xmat[i, a, 1] * qvel[i, 4]
                                + xmat[i, a, 2] * qvel[i, 5])
        w, y = xquat[i, 0], xquat[i, 2]
        w2, y2 = w * w, y * y
        inv = 1.0 / max(w2 + y2, 1e-12)
        o[KIN_HEADING] = 2.0 * w * y * inv
        o[KIN_HEADING + 1] = (w2 - y2) * inv
        psi = 2.0 * math.atan2(y, w)
        s, c = math.sin(psi), math.cos(psi)
        o[KIN_EXC], o[KIN_EXC + 1], o[KIN_EXC + 2] = c, 0.0, -s
        o[KIN_EZC], o[KIN_EZC + 1], o[KIN_EZC + 2] = s, 0.0, c
        ex, ey, ez = xmat[i, 0, 1], xmat[i, 1, 1], xmat[i, 2, 1]
        wx, wy, wz = o[KIN_OMEGA], o[KIN_OMEGA + 1], o[KIN_OMEGA + 2]
        sx = _clip1(ex * c - ez * s)
        sz = _clip1(ex * s + ez * c)
        o[KIN_THETA] = math.asin(sx)
        o[KIN_THETA + 1] = -_wrap(psi)
        o[KIN_THETA + 2] = math.asin(sz)
        dex = wy * ez - wz * ey
        dez = wx * ey - wy * ex
        o[KIN_THETA_DOT] = (dex * c - dez * s - wy * sz) / max(math.sqrt(1.0 - sx * sx), 1e-6)
        o[KIN_THETA_DOT + 1] = -wy
        o[KIN_THETA_DOT + 2] = (dex * s + dez * c + wy * sx) / max(math.sqrt(1.0 - sz * sz),
                                                                  1e-6)
        o[KIN_FN] = 0.0
        o[KIN_ALPHA] = o[KIN_ALPHA + 1] = o[KIN_ALPHA + 2] = 0.0
    if len(efc_force) and floor >= 0:
        for c in range(geom.shape[0]):
            if geom[c, 0] != floor:
                continue
            i = geom_owner[geom[c, 1]]
            if i >= n:
                continue
            f = efc_force[efc_adr[c]] if efc_adr[c] >= 0 else 0.0
            out[i, KIN_FN] += f
            out[i, KIN_ALPHA] += pos[c, 0] * f
            out[i, KIN_ALPHA + 2] += pos[c, 2] * f
    for i in range(n):
        o = out[i]
        if o[KIN_FN] > 0.0:
            inverse = 1.0 / max(o[KIN_FN], 1e-12)
            o[KIN_ALPHA] *= inverse
            o[KIN_ALPHA + 2] *= inverse
        else:  # in the air: the soles
            for a in range(3):
                o[KIN_ALPHA + a] = o[KIN_R + a] - com_height * o[KIN_ROT + 3 * a + 1]
    for k in range(len(warnings)):
        if warnings[k]:
            return True
    return False


@njit(cache=True)
def contacts(geom, pos, frame, efc_adr, efc_force, geom_owner, kin, state, ctrl_cop, ctrl_foot,
             point, force, cop, normal, foot) -> None:
    """sim.contacts.read_contacts, into ``point``, ``force`` (N, K, 3), ``cop``, ``foot``
    (N, 2) and ``normal`` (N,): per character its K strongest contacts with a positive
    normal force, in MuJoCo's order where two are equally strong, those where it is geom 2
    (the force on it along MuJoCo's normal) before those where it is geom 1 (reversed), as
    the numpy's lexsort, slot by slot (``geom_owner``: each geom's character, N for none);
    the floor's f_N and α from ``kin`` (the world's physics reading), and where a controller
    is (``state`` not empty) its CoP while it balances and its stance foot."""
    n, k_max = point.shape[0], point.shape[1]
    point[:] = 0.0
    force[:] = 0.0
    best = np.zeros((n, k_max))  # the normal forces in the slots so far
    used = np.zeros(n, np.int64)
    ncon = geom.shape[0]
    for e in range(2 * ncon):  # entries: each contact for geom 2's owner, then for geom 1's
        c = e % ncon
        i = geom_owner[geom[c, 1]] if e < ncon else geom_owner[geom[c, 0]]
        f = efc_force[efc_adr[c]] if efc_adr[c] >= 0 else 0.0
        if i >= n or not f > 0.0:
            continue
        m = used[i]
        at = m  # after every slot at least as strong (a tie keeps the earlier entry first)
        while at > 0 and best[i, at - 1] < f:
            at -= 1
        if at >= k_max:
            continue
        for j in range(min(m, k_max - 1), at, -1):  # the weaker ones move down a slot
            best[i, j] = best[i, j - 1]
            for a in range(3):
                point[i, j, a] = point[i, j - 1, a]
                force[i, j, a] = force[i, j - 1, a]
        used[i] = min(m + 1, k_max)
        best[i, at] = f
        signed = f if e < ncon else f * -1.0
        for a in range(3):
            point[i, at, a] = pos[c, a]
            force[i, at, a] = frame[c, a] * signed
    for i in range(n):
        normal[i] = kin[i, KIN_FN]
        cop[i, 0], cop[i, 1] = kin[i, KIN_ALPHA], kin[i, KIN_ALPHA + 2]
        if len(state):
            if state[i] == UPRIGHT and normal[i] > 0.0:
                cop[i, 0], cop[i, 1] = ctrl_cop[i, 0], ctrl_cop[i, 1]
            foot[i, 0], foot[i, 1] = ctrl_foot[i, 0], ctrl_foot[i, 1]
        else:
            foot[i, 0], foot[i, 1] = cop[i, 0], cop[i, 1]


# -- the law ---------------------------------------------------------------------------------------
@njit(cache=True)
def control(t, kin, p, state, since, foot, swing_end, lost, cop, stand_axis, stand_angle,
            stand_twist, stand_pivot, behavior, goal_position, goal_heading, any_position,
            any_heading, held_force, held_point, held_torque, impacts, last_end, applied_force,
            applied_point, xfrc) -> int:
    """One step of World.step's law before ``mj_step``: Controller.update_states,
    CharacterAI.update, Controller.wrench and World._add_external, on the controller's and
    the AI's arrays in place, the wrench written to ``xfrc`` (N, 6). Returns
    :data:`CHANGED` | :data:`ALL_UPRIGHT` bits."""
    n = kin.shape[0]
    all_upright = True
    trigger = False
    for i in range(n):
        all_upright = all_upright and state[i] == UPRIGHT
        trigger = trigger or kin[i, KIN_ROT + 4] < p[P_COS_FALL] or lost[i]
    changed = False
    if not all_upright or trigger:
        all_upright = True
        for i in range(n):
            changed = _update_state(i, t, kin[i], p, state, since, foot, swing_end, lost, cop,
                                    stand_axis, stand_angle, stand_twist, stand_pivot,
                                    behavior[i]) or changed
            all_upright = all_upright and state[i] == UPRIGHT
    ai_off = all_upright and not any_position
    any_torque = False
    any_force = False
    for i in range(n):
        for a in range(3):
            any_torque = any_torque or held_torque[i, a] != 0.0
            any_force = any_force or held_force[i, a] != 0.0
    active = False
    if t < last_end:
        mid = t + 0.5 * p[P_DT]
        for k in range(impacts.shape[0]):
            active = active or (impacts[k, IMP_START] <= mid and mid < impacts[k, IMP_END])
    else:
        mid = t
    external = active or any_force
    if not external:
        zero = True
        for i in range(n):
            for a in range(3):
                zero = zero and applied_force[i, a] == 0.0
        if not zero:
            applied_force[:] = 0.0
            applied_point[:] = 0.0
    for i in range(n):
        k = kin[i]
        vx = vz = 0.0
        if ai_off:
            behavior[i] = WALK_AND_FALL
        else:
            vx, vz = _ai(i, t, k, p, state[i], since[i], stand_pivot[i], goal_position[i],
                         behavior)
        f = xfrc[i]
        f[:] = 0.0
        s = state[i]
        if s == UPRIGHT:
            _balance(i, t, k, p, vx, vz, any_heading, goal_heading[i], foot, swing_end, lost,
                     cop, f)
        elif s == FALLING or s == FALLEN:
            _brake(k, p, f)
        else:
            _stand(t, k, p, since[i], stand_axis[i], stand_angle[i], stand_twist[i],
                   stand_pivot[i], f)
        if any_torque:
            for a in range(3):
                f[3 + a] += held_torque[i, a]
        if external:
            _external(i, k, held_force[i], held_point[i], impacts, mid, active, f,
                      applied_force[i], applied_point[i])
    return (CHANGED if changed else 0) | (ALL_UPRIGHT if all_upright else 0)


@njit(cache=True)
def _update_state(i, t, k, p, state, since, foot, swing_end, lost, cop, stand_axis,
                  stand_angle, stand_twist, stand_pivot, behavior) -> bool:
    """Controller.update_states for character ``i``; whether its state changed."""
    tilt = math.acos(_clip1(k[KIN_ROT + 4]))
    speed = _norm3(k[KIN_V], k[KIN_V + 1], k[KIN_V + 2])
    rate = _norm3(k[KIN_OMEGA], k[KIN_OMEGA + 1], k[KIN_OMEGA + 2])
    at_rest = speed < p[P_REST_SPEED] and rate < p[P_REST_RATE]
    s = state[i]
    new = s
    if s == UPRIGHT and (tilt > p[P_FALL_TILT] or lost[i]):
        new = FALLING
    if s == FALLING and tilt < p[P_RECOVER_TILT] and at_rest:
        new = UPRIGHT
    if s == FALLING and tilt > p[P_LYING_TILT] and at_rest:
        new = FALLEN
    if s == FALLEN and tilt < p[P_RECOVER_TILT] and at_rest:
        new = UPRIGHT
    if s == FALLEN and behavior == STAND_UP:
        new = STANDING_UP
    progress = (t - since[i]) / p[P_STAND_DURATION]
    done = progress >= 1.0 and tilt < p[P_UPRIGHT_TILT] and rate < p[P_REST_RATE]
    if s == STANDING_UP and done:
        new = UPRIGHT
    if s == STANDING_UP and behavior == WALK_AND_FALL:
        new = FALLEN
    if new == s:
        return False
    if new == STANDING_UP:  # Controller._plan_standing
        q0, q1, q2, q3 = k[KIN_QUAT], k[KIN_QUAT + 1], k[KIN_QUAT + 2], k[KIN_QUAT + 3]
        w0, w1, w2, w3 = q0 * 1.0 + 1e-12, q1 * 0.0 + 0.0, q2 * 1.0 + 0.0, q3 * 0.0 + 0.0
        norm = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2 + w3 * w3)
        w0, w1, w2, w3 = w0 / norm, w1 / norm, w2 / norm, w3 / norm
        rx, ry, rz = _qlog(_qmul(q0, q1, q2, q3, w0, -w1, -w2, -w3))
        angle = _norm3(rx, ry, rz)
        if angle > 1e-9:
            d = max(angle, 1e-9)
            stand_axis[i, 0], stand_axis[i, 1], stand_axis[i, 2] = rx / d, ry / d, rz / d
        else:
            stand_axis[i, 0], stand_axis[i, 1], stand_axis[i, 2] = 1.0, 0.0, 0.0
        stand_angle[i] = angle
        stand_twist[i, 0], stand_twist[i, 1], stand_twist[i, 2], stand_twist[i, 3] = \
            w0, w1, w2, w3
        for a in range(3):
            stand_pivot[i, a] = k[KIN_R + a] - p[P_COM] * k[KIN_ROT + 3 * a + 1]
        stand_pivot[i, 1] = 0.0
    lost[i] = False
    if new == UPRIGHT:  # Controller.plant_feet
        foot[i, 0], foot[i, 1] = k[KIN_R], k[KIN_R + 2]
        cop[i, 0], cop[i, 1] = foot[i, 0], foot[i, 1]
        swing_end[i] = np.inf
    state[i] = new
    since[i] = t
    return True


@njit(cache=True)
def _ai(i, t, k, p, s, since, pivot, goal, behavior):
    """CharacterAI.update for character ``i``: its behaviour, and its target velocity (x, z)."""
    side_ok = abs(k[KIN_THETA]) < p[P_SIDE_TILT]
    still = _norm3(k[KIN_V], k[KIN_V + 1], k[KIN_V + 2]) < p[P_SLIDE_SPEED]
    sx = (k[KIN_R] - p[P_COM] * k[KIN_ROT + 1] - pivot[0]) * 1.0
    sy = (k[KIN_R + 1] - p[P_COM] * k[KIN_ROT + 4] - pivot[1]) * 0.0
    sz = (k[KIN_R + 2] - p[P_COM] * k[KIN_ROT + 7] - pivot[2]) * 1.0
    planted = _norm3(sx, sy, sz) < p[P_SLIDE_DISTANCE]
    lain = s == FALLEN and t - since >= p[P_FALLEN_WAIT]
    if lain and side_ok and still:
        behavior[i] = STAND_UP
    if s == STANDING_UP and not (side_ok and planted):
        behavior[i] = WALK_AND_FALL
    if s == UPRIGHT or (s == FALLEN and not lain):
        behavior[i] = WALK_AND_FALL
    if math.isnan(goal[0]):
        return 0.0, 0.0
    dx, dy, dz = (goal[0] - k[KIN_R]) * 1.0, (goal[1] - k[KIN_R + 1]) * 0.0, \
        (goal[2] - k[KIN_R + 2]) * 1.0
    dist = _norm3(dx, dy, dz)
    speed = min(p[P_WALK_GAIN] * dist, p[P_WALK_SPEED])
    if dist < p[P_ARRIVE]:
        speed = 0.0
    d = max(dist, 1e-9)
    return dx / d * speed, dz / d * speed


@njit(cache=True)
def _balance(i, t, k, p, vx, vz, any_heading, goal_heading, foot, swing_end, lost, cop, out):
    """Controller._balance for character ``i``: the wrench into ``out`` (6,)."""
    rx, ry, rz = k[KIN_R], k[KIN_R + 1], k[KIN_R + 2]
    wx, wy, wz = k[KIN_OMEGA], k[KIN_OMEGA + 1], k[KIN_OMEGA + 2]
    hx, hz = k[KIN_HEADING], k[KIN_HEADING + 1]
    f_n, ay = k[KIN_FN], k[KIN_ALPHA + 1]
    lean_x, lean_z = k[KIN_ROT + 1], k[KIN_ROT + 7]
    rate_x = wy * k[KIN_ROT + 7] - wz * k[KIN_ROT + 4]
    rate_z = wx * k[KIN_ROT + 4] - wy * k[KIN_ROT + 1]
    vhx, vhz = k[KIN_V] - vx, k[KIN_V + 2] - vz
    xi_x = rx + vhx * p[P_INV_OMEGA] + p[P_LEAN] * lean_x + p[P_LEAN_RATE] * rate_x
    xi_z = rz + vhz * p[P_INV_OMEGA] + p[P_LEAN] * lean_z + p[P_LEAN_RATE] * rate_z
    fx, fz = foot[i, 0], foot[i, 1]
    n_cop = _ellipse(xi_x - fx, xi_z - fz, hx, hz, p, P_COP)
    n_left = _ellipse(fx - rx, fz - rz, hx, hz, p, P_REACH)
    left = n_left > _EDGE
    swinging = swing_end[i] < np.inf
    is_lost = left and not swinging
    if swinging and (swing_end[i] <= t or left):
        tx, tz = xi_x - rx, xi_z - rz
        reach = _ellipse(tx, tz, hx, hz, p, P_REACH)
        short = _ellipse(tx, tz, hx, hz, p, P_FAR)
        d = max(reach, 1.0)
        fx, fz = rx + tx / d, rz + tz / d
        foot[i, 0], foot[i, 1] = fx, fz
        swing_end[i] = np.inf
        is_lost = short > 1.0
        n_cop = _ellipse(xi_x - fx, xi_z - fz, hx, hz, p, P_COP)
    if n_cop > 1.0 and swing_end[i] == np.inf:
        swing_end[i] = t + p[P_STEP_TIME]
    d = max(n_cop, 1.0)
    bx, bz = fx + (xi_x - fx) / d, fz + (xi_z - fz) / d
    arm_x, arm_z = bx - rx, bz - rz
    height = ry - ay
    f0 = (p[P_TRUNK_P] * lean_x + p[P_TRUNK_D] * rate_x - f_n * arm_x) / height
    f1 = (p[P_TRUNK_P] * lean_z + p[P_TRUNK_D] * rate_z - f_n * arm_z) / height
    mag = math.hypot(f0, f1)
    scale = min(min(p[P_MU] * f_n, p[P_MAX_LEG]) / max(mag, 1e-12), 1.0)
    if p[P_MIN_LEG] > 0.0 and mag < p[P_MIN_LEG]:
        scale = 0.0
    f0 *= scale
    f1 *= scale
    w_y = wy
    if any_heading:
        err = _wrap(goal_heading + k[KIN_THETA + 1])
        if math.isnan(err):
            err = 0.0
        elif math.isinf(err):
            err = 1.7976931348623157e308 if err > 0 else -1.7976931348623157e308
        turn = min(max(p[P_HEADING_GAIN] * err, -p[P_TURN_RATE]), p[P_TURN_RATE])
        w_y = w_y - (turn if swing_end[i] == np.inf and n_cop <= 1.0 else 0.0)
    tau_max = p[P_YAW_LIMIT] * f_n
    tau_y = max(min(-p[P_YAW_KD] * w_y, tau_max), -tau_max)
    down = ay - ry
    shift_x = (bx - k[KIN_ALPHA]) * f_n
    shift_z = (bz - k[KIN_ALPHA + 2]) * f_n
    out[0], out[2] = f0, f1
    out[3] = down * f1 - shift_z
    out[4] = arm_z * f0 - arm_x * f1 + tau_y
    out[5] = shift_x - down * f0
    lost[i] = is_lost
    cop[i, 0], cop[i, 1] = bx, bz


@njit(cache=True)
def _brake(k, p, out) -> None:
    """Controller._brake for one character."""
    c = -p[P_BRAKE_KD]
    x, y, z = c * (k[KIN_V] * 1.0), c * (k[KIN_V + 1] * 0.0), c * (k[KIN_V + 2] * 1.0)
    scale = min(1.0, p[P_MAX_LEG] / max(_norm3(x, y, z), 1e-12))
    out[0], out[1], out[2] = x * scale, y * scale, z * scale
    tilt = math.acos(_clip1(k[KIN_ROT + 4]))
    kd = -(p[P_LYING_KD] if tilt > p[P_LYING_TILT] else p[P_BRAKE_ROT_KD])
    for a in range(3):
        out[3 + a] = kd * k[KIN_OMEGA + a]


@njit(cache=True)
def _stand(t, k, p, since, axis, angle, twist, pivot, out) -> None:
    """Controller._stand for one character."""
    progress = min(max((t - since) / p[P_STAND_DURATION], 0.0), 1.0)
    s = progress * progress * (3.0 - 2.0 * progress)
    half = 0.5 * (angle * (1.0 - s))
    sh = math.sin(half)
    s0, s1, s2, s3 = math.cos(half), sh * axis[0], sh * axis[1], sh * axis[2]
    g0, g1, g2, g3 = _qmul(s0, s1, s2, s3, twist[0], twist[1], twist[2], twist[3])
    q = k[KIN_QUAT:KIN_QUAT + 4]
    e = _qlog(_qmul(g0, g1, g2, g3, q[0], -q[1], -q[2], -q[3]))
    for a in range(3):
        out[3 + a] = p[P_STAND_KP] * e[a] - p[P_STAND_KD] * k[KIN_OMEGA + a]
    # rotate(swing, e_y): t = 2 u × e_y, then e_y + w t + u × t
    vx, vy, vz = 0.0, 1.0, 0.0
    tx, ty, tz = 2.0 * (s2 * vz - s3 * vy), 2.0 * (s3 * vx - s1 * vz), 2.0 * (s1 * vy - s2 * vx)
    up = (vx + s0 * tx + s2 * tz - s3 * ty, vy + s0 * ty + s3 * tx - s1 * tz,
          vz + s0 * tz + s1 * ty - s2 * tx)
    e_y = (0.0, 1.0, 0.0)
    for a in range(3):
        target = pivot[a] + p[P_COM] * up[a]
        out[a] = (p[P_WEIGHT] * e_y[a] + p[P_STAND_POS_KP] * (target - k[KIN_R + a])
                  - p[P_STAND_POS_KD] * k[KIN_V + a])


@njit(cache=True)
def _external(i, k, held_f, held_p, impacts, mid, active, out, applied_f, applied_p) -> None:
    """World._add_external for character ``i`` (held torque already added): the held force
    and the impacts acting in this step, added to ``out`` and kept as what was applied."""
    ef0, ef1, ef2 = held_f[0], held_f[1], held_f[2]
    held = ef0 != 0.0 or ef1 != 0.0 or ef2 != 0.0
    ep0 = ep1 = ep2 = 0.0
    if held:
        ep0, ep1, ep2 = held_p[0], held_p[1], held_p[2]
        d0, d1, d2 = held_p[0] - k[KIN_R], held_p[1] - k[KIN_R + 1], held_p[2] - k[KIN_R + 2]
        out[3] += d1 * ef2 - d2 * ef1
        out[4] += d2 * ef0 - d0 * ef2
        out[5] += d0 * ef1 - d1 * ef0
    if active:
        for j in range(impacts.shape[0]):
            row = impacts[j]
            if not (row[IMP_START] <= mid and mid < row[IMP_END]) or int(row[IMP_ID]) != i:
                continue
            if math.isnan(row[IMP_FORCE_W]):  # the direction is frozen when it starts
                for a in range(3):
                    row[IMP_FORCE_W + a] = (row[IMP_FORCE_C] * k[KIN_EXC + a]
                                            + row[IMP_FORCE_C + 2] * k[KIN_EZC + a])
            g0, g1, g2 = row[IMP_FORCE_W], row[IMP_FORCE_W + 1], row[IMP_FORCE_W + 2]
            pl = row[IMP_POINT:IMP_POINT + 3]
            pt = np.empty(3)
            for a in range(3):
                pt[a] = k[KIN_R + a] + (k[KIN_ROT + 3 * a] * pl[0] + k[KIN_ROT + 3 * a + 1] * pl[1]
                                        + k[KIN_ROT + 3 * a + 2] * pl[2])
            ef0, ef1, ef2 = ef0 + g0, ef1 + g1, ef2 + g2
            d0, d1, d2 = pt[0] - k[KIN_R], pt[1] - k[KIN_R + 1], pt[2] - k[KIN_R + 2]
            out[3] += d1 * g2 - d2 * g1
            out[4] += d2 * g0 - d0 * g2
            out[5] += d0 * g1 - d1 * g0
            ep0, ep1, ep2 = pt[0], pt[1], pt[2]
    out[0] += ef0
    out[1] += ef1
    out[2] += ef2
    applied_f[0], applied_f[1], applied_f[2] = ef0, ef1, ef2
    applied_p[0], applied_p[1], applied_p[2] = ep0, ep1, ep2


# -- the routed forces of a step (interact.router): pieces in, each character's wrench out ---------
# a piece: one route's force acting on one character this step, in its frame, at a body point
FRAME_WORLD, FRAME_BODY, FRAME_HEADING = 0, 1, 2
PC_ROUTE, PC_CHAR, PC_FRAME, PC_FORCE, PC_TORQUE, PC_POINT = 0, 1, 2, 3, 6, 9  # frame's force,
PC_EXC, PC_EZC = 12, 15  # torque; S_r point; the heading frame's axes (FRAME_HEADING)
PC_DROPPED = 18  # set by wrench_sum: the piece was not finite and left out
PC_WIDTH = 19
# what wrench_sum returns
W_ACTS, W_DROPPED, W_NONE, W_NOT_FINITE = 1, 2, 4, 8


def applied_size(n_routes: int, n: int) -> int:
    """Length of wrench_sum's ``out``: wrench (3, n, 3), pushed (n), then per route its force
    (3), point (3), whether it acted and its character."""
    return 10 * n + 8 * n_routes


@njit(cache=True)
def wrench_sum(r, rot, pieces, k, char, out, held_force, held_point, held_torque) -> int:
    """interact.router's output for one step, from its ``k`` pieces (rows of ``pieces``, the
    PC_* columns; the characters' centres ``r`` (N, 3) and orientations ``rot`` (N, 3, 3)):
    each piece's force, torque and point in the world (a piece not finite is marked
    PC_DROPPED and left out), summed per route and per character (the resultant at the
    magnitude-weighted mean point, and the couple that keeps the torque about the centre
    exact) into ``out`` (:func:`applied_size`), and the wrench held on the world
    (``held_*``) unless it is not finite. The router's Python arithmetic, in its order.
    Returns W_* bits (W_NONE: no piece was left)."""
    n, nr = r.shape[0], char.shape[0]
    rf, rp, ra, rc = 10 * n, 10 * n + 3 * nr, 10 * n + 6 * nr, 10 * n + 7 * nr
    out[:] = 0.0
    for i in range(nr):
        out[rc + i] = char[i]
    code = 0
    left = 0
    for j in range(k):
        pc = pieces[j]
        c = int(pc[PC_CHAR])
        f0, f1, f2 = pc[PC_FORCE], pc[PC_FORCE + 1], pc[PC_FORCE + 2]
        t0, t1, t2 = pc[PC_TORQUE], pc[PC_TORQUE + 1], pc[PC_TORQUE + 2]
        m = rot[c]
        frame = int(pc[PC_FRAME])
        if frame == FRAME_BODY:
            f0, f1, f2 = (m[0, 0] * f0 + m[0, 1] * f1 + m[0, 2] * f2,
                          m[1, 0] * f0 + m[1, 1] * f1 + m[1, 2] * f2,
                          m[2, 0] * f0 + m[2, 1] * f1 + m[2, 2] * f2)
            t0, t1, t2 = (m[0, 0] * t0 + m[0, 1] * t1 + m[0, 2] * t2,
                          m[1, 0] * t0 + m[1, 1] * t1 + m[1, 2] * t2,
                          m[2, 0] * t0 + m[2, 1] * t1 + m[2, 2] * t2)
        elif frame == FRAME_HEADING:
            x, z = pc[PC_EXC:PC_EXC + 3], pc[PC_EZC:PC_EZC + 3]
            f0, f1, f2 = (f0 * x[0] + f2 * z[0], f0 * x[1] + f2 * z[1] + f1,
                          f0 * x[2] + f2 * z[2])
            t0, t1, t2 = (t0 * x[0] + t2 * z[0], t0 * x[1] + t2 * z[1] + t1,
                          t0 * x[2] + t2 * z[2])
        q0, q1, q2 = pc[PC_POINT], pc[PC_POINT + 1], pc[PC_POINT + 2]
        p0 = r[c, 0] + (m[0, 0] * q0 + m[0, 1] * q1 + m[0, 2] * q2)
        p1 = r[c, 1] + (m[1, 0] * q0 + m[1, 1] * q1 + m[1, 2] * q2)
        p2 = r[c, 2] + (m[2, 0] * q0 + m[2, 1] * q1 + m[2, 2] * q2)
        total = (f0 + f1 + f2) + (p0 + p1 + p2) + (t0 + t1 + t2)
        if not math.isfinite(total):
            pc[PC_DROPPED] = 1.0
            code |= W_DROPPED
            continue
        pc[PC_DROPPED] = 0.0
        left += 1
        # the piece in the world, kept in its row for the sums below
        pc[PC_FORCE], pc[PC_FORCE + 1], pc[PC_FORCE + 2] = f0, f1, f2
        pc[PC_TORQUE], pc[PC_TORQUE + 1], pc[PC_TORQUE + 2] = t0, t1, t2
        pc[PC_POINT], pc[PC_POINT + 1], pc[PC_POINT + 2] = p0, p1, p2
        i = int(pc[PC_ROUTE])
        if out[ra + i] != 0.0:
            for a in range(3):
                out[rf + 3 * i + a] += pc[PC_FORCE + a]
        else:
            for a in range(3):
                out[rf + 3 * i + a] = pc[PC_FORCE + a]
        for a in range(3):
            out[rp + 3 * i + a] = pc[PC_POINT + a]
        out[ra + i] = 1.0
    if left == 0:
        return code | W_NONE
    for j in range(k):
        pc = pieces[j]
        c = int(pc[PC_CHAR])
        if pc[PC_DROPPED] != 0.0 or out[9 * n + c] != 0.0:
            continue
        out[9 * n + c] = 1.0  # the character's first piece: its wrench, once
        count = 0
        for jj in range(j, k):
            if pieces[jj, PC_DROPPED] == 0.0 and int(pieces[jj, PC_CHAR]) == c:
                count += 1
        if count == 1:
            for a in range(3):
                out[3 * c + a] = pc[PC_FORCE + a]
                out[3 * n + 3 * c + a] = pc[PC_POINT + a]
                out[6 * n + 3 * c + a] = pc[PC_TORQUE + a]
        else:
            _resultant(r[c], pieces, j, k, c, out, n)
    total = 0.0
    for c in range(n):
        pushed = False
        for a in range(3):
            pushed = pushed or out[3 * c + a] != 0.0 or out[6 * n + 3 * c + a] != 0.0
        out[9 * n + c] = 1.0 if pushed else 0.0
        if pushed:
            code |= W_ACTS
        for a in range(9):
            total += out[3 * (a // 3) * n + 3 * c + a % 3]
    if not math.isfinite(total):
        return code | W_NOT_FINITE
    for c in range(n):
        for a in range(3):
            held_force[c, a] = out[3 * c + a]
            held_point[c, a] = out[3 * n + 3 * c + a]
            held_torque[c, a] = out[6 * n + 3 * c + a]
    return code


@njit(cache=True)
def _resultant(rc, pieces, first, k, c, out, n) -> None:
    """Several pieces on character ``c``: the resultant at the magnitude-weighted mean point
    and the couple that makes the total torque about the centre ``rc`` exact, into ``out``."""
    force = np.zeros(3)
    torque = np.zeros(3)
    couple = np.zeros(3)
    wp = np.zeros(3)
    mean = np.zeros(3)
    weight = 0.0
    count = 0
    for j in range(first, k):
        pc = pieces[j]
        if pc[PC_DROPPED] != 0.0 or int(pc[PC_CHAR]) != c:
            continue
        f, p, tq = pc[PC_FORCE:PC_FORCE + 3], pc[PC_POINT:PC_POINT + 3], pc[PC_TORQUE:PC_TORQUE + 3]
        for a in range(3):
            force[a] += f[a]
            torque[a] += tq[a]
        w = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
        weight += w
        for a in range(3):
            wp[a] = wp[a] + p[a] * w
            mean[a] += p[a]
        d0, d1, d2 = p[0] - rc[0], p[1] - rc[1], p[2] - rc[2]
        couple[0] += d1 * f[2] - d2 * f[1]
        couple[1] += d2 * f[0] - d0 * f[2]
        couple[2] += d0 * f[1] - d1 * f[0]
        count += 1
    point = np.empty(3)
    for a in range(3):
        point[a] = wp[a] / weight if weight > 0 else mean[a] / count
    d0, d1, d2 = point[0] - rc[0], point[1] - rc[1], point[2] - rc[2]
    arm = (d1 * force[2] - d2 * force[1], d2 * force[0] - d0 * force[2],
           d0 * force[1] - d1 * force[0])
    for a in range(3):
        out[3 * c + a] = force[a]
        out[3 * n + 3 * c + a] = point[a]
        out[6 * n + 3 * c + a] = torque[a] + (couple[a] - arm[a])
