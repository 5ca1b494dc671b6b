"""The world: MuJoCo physics for N characters plus objects, with controller, AI and impacts.

One :meth:`World.step` is the paper's loop body: read each rigid body's state, let the AI and
the controller decide, add external forces (held device forces and scheduled impacts), and
advance MuJoCo by one step. Everything is vectorised over characters; the simulated clock is
MuJoCo's, so identical inputs give identical trajectories.

The law runs compiled (sim.kernels: two kernel calls around ``mj_step``); ``reference=True``
runs the numpy law of sim/controller.py and sim/ai.py instead, the reference the kernels are
tested against. Both keep the same state, so one's saved state restores into the other.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from common.errors import UserError
from sim import kernels
from sim import model as _model
from sim.ai import CharacterAI
from sim.config import TABLES, SimConfig
from sim.contacts import CONTACT_SLOTS, Contacts, read_contacts
from sim.controller import Controller, Kinematics, Support
from sim.impacts import Impact, impact_geometry, impact_problem
from sim.model import ProxyBody, build_model
from sim.state import UPRIGHT, CharacterState, heading_vector, rigid_body_angles

_CONDIM_FRICTIONLESS, _CONDIM_FRICTION = 1, 3
# MuJoCo warnings whose ``lastinfo`` is the index of the DOF that went bad
_DOF_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                 mujoco.mjtWarning.mjWARN_BADQVEL)
# what mj_step reads: the full physics (time, qpos, qvel, act, ...), the user inputs
# (xfrc_applied, ...) and the solver's warm start, so a restored world steps bit for bit alike
_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
# World attributes that are the world's structure or views into MuJoCo's data, not its state
_STRUCTURE = frozenset(("cfg", "n", "model", "layout", "data", "_xpos", "_xquat", "_xmat",
                        "_qvel", "_xfrc", "_warnings", "_geom_owner", "reference", "_params",
                        "_kin_views"))
LIVE_TABLES = ("controller", "ai", "impacts")
"""The config tables a running world takes over (:meth:`World.reconfigure`); the others
(and ``[controller] enabled``) build the model or decide what exists: a new world."""


class UnstableSimulation(UserError):
    """MuJoCo warned during a step (a huge force, a full contact buffer): it would have reset
    the world or dropped contacts, so the world refuses to go on instead."""


@dataclass(frozen=True)
class WorldState:
    """A moment of a world, to go on from exactly (:meth:`World.restore_state`): MuJoCo's
    integration state and the friction it was stepping with, and the project's own (the
    controller and its state machine, the AI, held forces, scheduled impacts)."""

    physics: np.ndarray
    geom_condim: np.ndarray
    own: dict[str, Any]


class World:
    def __init__(self, cfg: SimConfig, n_characters: int = 1,
                 proxies: tuple[ProxyBody, ...] = (), *, reference: bool = False) -> None:
        """``reference``: step with the numpy law instead of the compiled one (see above)."""
        if n_characters < 1:
            raise ValueError("a world needs at least one character")
        self.cfg = cfg
        self.n = n_characters
        self.reference = reference
        # proxies: haptic proxy bodies after the objects, driven by sim.coupling
        self.model, self.layout = build_model(cfg, n_characters, proxies)
        self.data = mujoco.MjData(self.model)
        n = n_characters
        # Characters are bodies 1..N and own the first N free joints: take views once.
        d = self.data
        self._xpos = d.xpos[1 : n + 1]
        self._xquat = d.xquat[1 : n + 1]
        self._xmat = d.xmat[1 : n + 1].reshape(n, 3, 3)
        self._qvel = d.qvel[: 6 * n].reshape(n, 6)
        self._xfrc = d.xfrc_applied[1 : n + 1]
        self.controller = Controller(cfg, n) if cfg.controller.enabled else None
        self.ai = CharacterAI(cfg, n)
        # Held external forces (device input), world frame; and scheduled impacts.
        self.held_force = np.zeros((n, 3))
        self.held_point = np.zeros((n, 3))
        self.held_torque = np.zeros((n, 3))  # pure couple (world frame), on top of the force
        self._impacts = _ImpactTable()
        # What was applied in the last step, for recording: total force and its point.
        self.applied_force = np.zeros((n, 3))
        self.applied_point = np.zeros((n, 3))
        self._friction_on = np.ones(n, dtype=bool)
        self._warnings = self.data.warning.number  # a view: MuJoCo's warning counters
        self.failed: str | None = None  # why the world stopped for good (UnstableSimulation)
        self.failed_at = 0.0
        self.mj_step_ns = 0  # how long the last bare mj_step took (the loop's yardstick)
        # Which character owns each geom (n: none), to sum the floor's contact forces.
        self._geom_owner = np.full(self.model.ngeom, n, dtype=np.int64)
        self._geom_owner[self.layout.char_geoms] = np.arange(n)[:, None]
        # What the law reads, as the last physics step left it: the kinematics and the floor's
        # support (f_N and α), one row per character in sim.kernels' layout (kept as state, so
        # that a restored world reads exactly what it read then; MuJoCo's xpos after a step
        # is that of the step's start, not what mj_forward would make of the restored qpos).
        self._kbuf = np.zeros((n, kernels.KIN_WIDTH))
        self._kin_views: Kinematics | None = None
        self._params = self._kernel_params()
        mujoco.mj_forward(self.model, self.data)
        if not self.reference:  # the kernels a step calls, compiled (or loaded from the
            # disk cache) now, without running them: never in a step (a live tick)
            kernels.compile_for(kernels.read_physics, self._physics_args(), strided=(4, 5, 6))
            con, xyz, xz = self.data.contact, np.zeros((n, CONTACT_SLOTS, 3)), np.zeros((n, 2))
            kernels.compile_for(kernels.contacts, (
                con.geom, con.pos, con.frame, con.efc_address, self.data.efc_force,
                self._geom_owner, self._kbuf, np.zeros(n, np.int64), xz, xz, xyz, xyz, xz,
                np.zeros(n), xz), strided=(0, 1, 2, 3))
            if self._params is not None:
                kernels.compile_for(kernels.control, self._control_args(0.0))
        self._read_physics(0.0)
        if self.controller is not None:
            self._set_friction(self.controller.state != UPRIGHT)
            self.controller.plant_feet(np.ones(n, dtype=bool), self._kin)

    @classmethod
    def load_kernels(cls, cfg: SimConfig) -> None:
        """Compile (or load from numba's disk cache) what a world of ``cfg`` steps with, now:
        the first world of a process takes ~0.5 s to load them, later ones milliseconds. A
        session does this before it opens its devices, so that they do not deliver for that
        long before its first tick."""
        cls(cfg, 1)

    @property
    def time(self) -> float:
        """Simulated time; after an :class:`UnstableSimulation`, the time it happened (MuJoCo
        reset the data then: the world is not stepped again)."""
        return float(self.data.time) if self.failed is None else self.failed_at

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def _kin(self) -> Kinematics:
        """The physics reading as the numpy law reads it: views of ``_kbuf``."""
        kin = self._kin_views
        if kin is None or kin.buf is not self._kbuf:
            kin = self._kin_views = Kinematics(self._kbuf)
        return kin

    @property
    def kinematics(self) -> Kinematics:
        """The characters as the last step left them (r, rot, quat, v, omega, θ, θ̇ per
        character), as views, valid until the next step: what a reader needs every tick
        without :meth:`state`'s copies."""
        return self._kin

    @property
    def _support(self) -> Support:
        """f_N and α as the last physics step left them (views of ``_kbuf``)."""
        return self._kin.support

    def _kernel_params(self) -> np.ndarray | None:
        """The compiled law's parameters (None: the numpy law steps this world)."""
        if self.reference or self.controller is None:
            return None
        return kernels.params(self.cfg, self.controller)

    # -- inputs -------------------------------------------------------------------------
    def place(self, ids, position: np.ndarray, heading: np.ndarray) -> None:
        """Stand characters ``ids`` upright and at rest with their centres of mass at
        ``position`` (K, 3), facing heading θy ``heading`` (K,) radians: scenes and
        experiments that need characters off the start grid or turned, before they move."""
        ids = np.atleast_1d(np.asarray(ids, dtype=np.int64))
        position = np.asarray(position, dtype=float).reshape(-1, 3)
        psi = -np.broadcast_to(np.asarray(heading, dtype=float), ids.shape)
        if not (np.isfinite(position).all() and np.isfinite(psi).all()):
            raise ValueError("placement is not finite")
        qpos = self.data.qpos[: 7 * self.n].reshape(self.n, 7)
        qpos[ids, :3] = position
        qpos[ids, 3:] = np.column_stack([np.cos(psi / 2), np.zeros_like(psi), np.sin(psi / 2),
                                         np.zeros_like(psi)])
        self._qvel[ids] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self._read_physics(self.time)
        if self.controller is not None:  # standing where it was put, on a foot under it
            placed = np.zeros(self.n, dtype=bool)
            placed[ids] = True
            self.controller.plant_feet(placed, self._kin)

    def schedule_impact(self, impact: Impact) -> None:
        """Apply ``impact`` when the simulated clock reaches ``impact.at``."""
        problem = impact_problem(impact, self.cfg.character, self.n)
        if problem:
            raise ValueError(problem)
        point, force_c = impact_geometry(self.cfg.character, impact)
        self._impacts.add(impact, point, force_c)

    def set_external_force(self, ids, force: np.ndarray, point: np.ndarray) -> None:
        """Hold ``force`` (K, 3) at world ``point`` (K, 3) on characters ``ids`` until changed.
        Non-finite values are refused here so that they never reach MuJoCo."""
        force = np.asarray(force, dtype=float).reshape(-1, 3)
        point = np.asarray(point, dtype=float).reshape(-1, 3)
        if not math.isfinite(float(force.sum() + point.sum())):  # NaN and inf survive a sum
            raise ValueError("external force or point is not finite")
        self.held_force[ids] = force
        self.held_point[ids] = point

    def set_external_torque(self, ids, torque: np.ndarray) -> None:
        """Hold a pure torque (K, 3) (world frame, N m) on characters ``ids`` until changed:
        the part of a combined wrench that no single force at a point can carry."""
        torque = np.asarray(torque, dtype=float).reshape(-1, 3)
        if not math.isfinite(float(torque.sum())):
            raise ValueError("external torque is not finite")
        self.held_torque[ids] = torque

    def clear_external_forces(self) -> None:
        self.held_force[:] = 0.0
        self.held_torque[:] = 0.0

    # -- saving and restoring -----------------------------------------------------------------
    def save_state(self) -> WorldState:
        """Everything the next steps depend on (see :class:`WorldState`), copied."""
        physics = np.empty(mujoco.mj_stateSize(self.model, _STATE_SPEC))
        mujoco.mj_getState(self.model, self.data, physics, _STATE_SPEC)
        own = {k: v for k, v in vars(self).items() if k not in _STRUCTURE}
        return WorldState(physics, self.model.geom_condim.copy(),
                          copy.deepcopy(own, {id(self.cfg): self.cfg}))

    def restore_state(self, saved: WorldState) -> None:
        """Go back to ``saved`` (of this world, or of one built alike): the same inputs then
        give the same steps, bit for bit. ``saved`` stays as it is, to restore again."""
        if saved.physics.shape != (mujoco.mj_stateSize(self.model, _STATE_SPEC),):
            raise ValueError("the saved state is of a different world")
        for k, v in copy.deepcopy(saved.own, {id(self.cfg): self.cfg}).items():
            setattr(self, k, v)
        self.model.geom_condim[:] = saved.geom_condim
        mujoco.mj_setState(self.model, self.data, saved.physics, _STATE_SPEC)
        mujoco.mj_forward(self.model, self.data)  # positions of bodies for the readers
        for part in (self.controller, self.ai):  # the settings of now, the state of then
            if part is not None and part.cfg is not self.cfg:
                _go_on_with(part, self.cfg)
        self._params = self._kernel_params()

    def reconfigure(self, cfg: SimConfig) -> list[str]:
        """Go on with ``cfg``'s :data:`LIVE_TABLES` (the controller's gains anew, its state
        machine where it is); returns the other tables that differ from this world's, which
        it leaves as they are (they need a new world)."""
        restart = config_changes(self.cfg, cfg)[1]
        self.cfg = live_part(self.cfg, cfg)
        for part in (self.controller, self.ai):
            if part is not None:
                _go_on_with(part, self.cfg)
        self._params = self._kernel_params()
        return restart

    # -- stepping -----------------------------------------------------------------------
    def step(self) -> None:
        if self.failed is not None:
            raise UnstableSimulation(self.failed)
        p = self._params
        if p is None:
            self._step_reference()
            return
        t = self.data.time
        ctrl = self.controller
        code = kernels.control(*self._control_args(t))
        ctrl._all_upright = bool(code & kernels.ALL_UPRIGHT)
        if code & kernels.CHANGED:
            self._set_friction(ctrl.state != UPRIGHT)
        t0 = time.perf_counter_ns()
        mujoco.mj_step(self.model, self.data)
        self.mj_step_ns = time.perf_counter_ns() - t0
        self._read_physics(t)

    def _control_args(self, t: float) -> tuple:
        """What :func:`sim.kernels.control` is called with at time ``t``: the world's arrays."""
        ctrl, ai, imp = self.controller, self.ai, self._impacts
        return (t, self._kbuf, self._params, ctrl.state, ctrl.state_since, ctrl.foot,
                ctrl.swing_end, ctrl.lost, ctrl.cop, ctrl.stand_axis, ctrl.stand_angle,
                ctrl.stand_twist, ctrl.stand_pivot, ai.behavior, ai.goal_position,
                ai.goal_heading, ai._any_position, ai._any_heading, self.held_force,
                self.held_point, self.held_torque, imp.rows, imp.last_end, self.applied_force,
                self.applied_point, self._xfrc)

    def _step_reference(self) -> None:
        """:meth:`step` with the numpy law (and for worlds without a controller)."""
        t = self.time
        kin = self._kin
        force = np.zeros((self.n, 3))
        torque = np.zeros((self.n, 3))
        if self.controller is not None:
            ctrl = self.controller
            changed = ctrl.update_states(t, kin, self.ai.behavior)
            if np.count_nonzero(changed):
                self._set_friction(ctrl.state != UPRIGHT)
            v_target, heading_goal = self.ai.update(t, kin, ctrl)
            force, torque = ctrl.wrench(t, kin, v_target, heading_goal, self._support)
        self._add_external(t, kin, force, torque)
        self._xfrc[:, :3] = force
        self._xfrc[:, 3:] = torque
        t0 = time.perf_counter_ns()
        mujoco.mj_step(self.model, self.data)
        self.mj_step_ns = time.perf_counter_ns() - t0
        self._read_physics(t)

    def _read_physics(self, t: float) -> None:
        """After MuJoCo moved: stop if it warned, then read what the law reads into
        ``_kbuf`` (compiled, or with numpy for the reference)."""
        if self.reference:
            if np.count_nonzero(self._warnings):
                self._check_warnings(t)
            self._read_reference()
            return
        if kernels.read_physics(*self._physics_args()):
            self._check_warnings(t)

    def _physics_args(self) -> tuple:
        """What :func:`sim.kernels.read_physics` is called with: MuJoCo's data and ``_kbuf``
        (the contact fields, args 4 to 6, are strided views unless there are 0 or 1)."""
        d, con = self.data, self.data.contact
        return (self._xpos, self._xquat, self._xmat, self._qvel, con.geom, con.pos,
                con.efc_address, d.efc_force, self._geom_owner, self.layout.floor_geom,
                self.cfg.character.com_height, self._warnings, self._kbuf)

    def _check_warnings(self, t: float) -> None:
        """Raise :class:`UnstableSimulation` if MuJoCo warned: naming the time, the body
        (character, object or proxy) and the force on it. MuJoCo has by then reset the data
        of an unstable world; nothing after this step would be true."""
        counts = self._warnings
        if not counts.any():
            return
        kind = int(np.flatnonzero(counts)[0])
        text = _model.last_warning[0].split(" Time =")[0].rstrip(". ")
        where = "the world"
        if kind in [int(k) for k in _DOF_WARNINGS]:
            body = int(self.model.dof_bodyid[int(self.data.warning.lastinfo[kind])])
            where = self._body_label(body)
        self.failed_at = t
        self.failed = (f"t = {t:.3f} s: {where}: MuJoCo: {text}; stopped instead of "
                       "resetting the world")
        raise UnstableSimulation(self.failed)

    def _body_label(self, body: int) -> str:
        """``character I (external force F N)``, ``object NAME`` or ``proxy H``."""
        lay = self.layout
        hit = np.flatnonzero(lay.char_body == body)
        if len(hit):
            i = int(hit[0])
            f = float(np.linalg.norm(self.applied_force[i]))
            return f"character {i}" + (f" (external force {f:.3g} N)" if f else "")
        hit = np.flatnonzero(lay.object_body == body)
        if len(hit):
            return f"object {self.cfg.objects[int(hit[0])].name}"
        hit = np.flatnonzero(lay.proxy_body == body)
        return f"proxy {int(hit[0])}" if len(hit) else f"body {body}"

    def run(self, seconds: float) -> None:
        for _ in range(int(round(seconds / self.dt))):
            self.step()

    def _add_external(self, t: float, kin: Kinematics, force, torque) -> None:
        """Add held device forces and active impacts to the wrench; record what acted.
        (np.count_nonzero, not .any(): a tenth of the cost on these small arrays.)"""
        if np.count_nonzero(self.held_torque):
            torque += self.held_torque
        imp = self._impacts
        active = imp.active(t, self.dt)
        if active is None and not np.count_nonzero(self.held_force):
            if np.count_nonzero(self.applied_force):
                self.applied_force = np.zeros((self.n, 3))
                self.applied_point = np.zeros((self.n, 3))
            return
        held = self.held_force.any(axis=1)
        ext_f = self.held_force.copy()
        ext_p = np.where(held[:, None], self.held_point, 0.0)
        torque[held] += np.cross(self.held_point[held] - kin.r[held], self.held_force[held])
        if active is not None:
            ids = imp.ids[active]
            fresh = active[np.isnan(imp.force_world[active, 0])]
            if len(fresh):  # the direction is frozen in the world when the impact starts
                fc = imp.force_c[fresh]
                fid = imp.ids[fresh]
                imp.force_world[fresh] = fc[:, :1] * kin.exc[fid] + fc[:, 2:] * kin.ezc[fid]
            f = imp.force_world[active]
            rot, pl = kin.rot[ids], imp.point_local[active]
            p = kin.r[ids] + (rot[:, :, 0] * pl[:, 0:1] + rot[:, :, 1] * pl[:, 1:2]
                              + rot[:, :, 2] * pl[:, 2:3])
            np.add.at(ext_f, ids, f)
            np.add.at(torque, ids, np.cross(p - kin.r[ids], f))
            ext_p[ids] = p
        force += ext_f
        self.applied_force = ext_f
        self.applied_point = ext_p

    def support(self, kin: Kinematics | None = None) -> Support:
        """f_N and its point α for each character: the floor's normal contact forces of the
        last physics step (an elliptic cone's first row), summed over its geoms, acting on
        the floor plane (y = 0) at their force-weighted mean. Characters with none (in the
        air) get f_N = 0 at their soles."""
        n, d, floor = self.n, self.data, self.layout.floor_geom
        kin = self._kin if kin is None else kin
        point = np.zeros((n, 3))
        if not d.nefc or floor < 0:
            return Support(np.zeros(n), kin.r - self.cfg.character.com_height * kin.rot[:, :, 1])
        con = d.contact
        geom, pos = con.geom, con.pos
        # The floor's partner in each contact (MuJoCo puts a plane first), n for contacts
        # without the floor; a contact that is no constraint (address -1) has no force.
        owner = np.where(geom[:, 0] == floor, self._geom_owner[geom[:, 1]], n)
        adr = con.efc_address
        fn = np.where(adr >= 0, d.efc_force[adr], 0.0)
        normal = np.bincount(owner, weights=fn, minlength=n + 1)[:n]
        inverse = 1.0 / np.maximum(normal, 1e-12)
        point[:, 0] = np.bincount(owner, weights=pos[:, 0] * fn, minlength=n + 1)[:n] * inverse
        point[:, 2] = np.bincount(owner, weights=pos[:, 2] * fn, minlength=n + 1)[:n] * inverse
        air = normal <= 0.0
        if np.count_nonzero(air):
            point[air] = (kin.r - self.cfg.character.com_height * kin.rot[:, :, 1])[air]
        return Support(normal, point)

    def _set_friction(self, on: np.ndarray) -> None:
        """Frictionless while upright (the controller's f_F is the floor reaction), the
        floor's friction otherwise."""
        if (on == self._friction_on).all():
            return
        geoms = self.layout.char_geoms
        self.model.geom_condim[geoms[on].ravel()] = _CONDIM_FRICTION
        self.model.geom_condim[geoms[~on].ravel()] = _CONDIM_FRICTIONLESS
        self._friction_on = on.copy()

    def _read_reference(self) -> None:
        """The numpy reading of the physics into ``_kbuf`` (what kernels.read_physics
        computes; ω = R ω_body written out, in the kernel's order of the sums)."""
        kin = self._kin
        kin.r[:], kin.v[:], kin.quat[:], kin.rot[:] = (self._xpos, self._qvel[:, :3],
                                                        self._xquat, self._xmat)
        rot, w = kin.rot, self._qvel[:, 3:]
        kin.omega[:] = (rot[:, :, 0] * w[:, 0:1] + rot[:, :, 1] * w[:, 1:2]
                        + rot[:, :, 2] * w[:, 2:3])
        kin.heading[:] = heading_vector(kin.quat)
        kin.theta[:], kin.theta_dot[:], kin.exc[:], kin.ezc[:] = rigid_body_angles(
            kin.rot, kin.quat, kin.omega)
        support = self.support(kin)
        kin.support.normal[:], kin.support.point[:] = support.normal, support.point

    # -- outputs ------------------------------------------------------------------------
    def state(self, copy: bool = True) -> CharacterState:
        """The characters now. ``copy=False``: views of the world's arrays, valid until the
        next step, for a reader that copies what it needs at once (the loop's snapshot and
        state rows: no copy and ten views made per call)."""
        kin = Kinematics(self._kbuf.copy()) if copy else self._kin
        n = self.n
        ctrl_state = (
            self.controller.state if self.controller is not None
            else np.full(n, UPRIGHT, dtype=np.int64)
        )
        behavior = self.ai.behavior
        if copy:
            ctrl_state, behavior = ctrl_state.copy(), behavior.copy()
        return CharacterState(
            time=self.time, r=kin.r, rdot=kin.v, theta=kin.theta, theta_dot=kin.theta_dot,
            quat=kin.quat, rot=kin.rot, omega=kin.omega, state=ctrl_state, behavior=behavior,
        )

    def contacts(self) -> Contacts:
        """The characters' contacts and centres of pressure after the last step
        (:mod:`sim.contacts`): for a viewer, read when it is drawn or recorded."""
        return read_contacts(self.model, self.data, self.layout, self.controller,
                             self._support, self._geom_owner,
                             None if self.reference else self._kbuf)

    def object_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (K, 3) and orientations (K, 4) of the extra objects."""
        ids = self.layout.object_body
        return self.data.xpos[ids].copy(), self.data.xquat[ids].copy()


def config_changes(running: SimConfig, new: SimConfig) -> tuple[list[str], list[str]]:
    """The tables of ``new`` that differ from those of ``running``: (those a running world
    takes over, :data:`LIVE_TABLES`; those that need a new world, ``controller.enabled``
    among them)."""
    live, restart = [], []
    for t in (*TABLES, "objects"):
        was, now = getattr(running, t), getattr(new, t)
        if t == "controller" and now.enabled != was.enabled:
            restart.append("controller.enabled")
            now = replace(now, enabled=was.enabled)
        if now != was:
            (live if t in LIVE_TABLES else restart).append(t)
    return live, restart


def live_part(running: SimConfig, new: SimConfig) -> SimConfig:
    """``running`` with ``new``'s :data:`LIVE_TABLES` (what :meth:`World.reconfigure` runs)."""
    return replace(running, controller=replace(new.controller,
                                               enabled=running.controller.enabled),
                   ai=new.ai, impacts=new.impacts)


def _go_on_with(part: Any, cfg: SimConfig) -> None:
    """The controller or the AI ``part`` going on with ``cfg``: what its constructor derives
    from the config (gains, limits) is taken from a new one built on ``cfg``; the rest, on
    which new ones built on either config agree, is its state, and stays."""
    kind = type(part)
    before, after = vars(kind(part.cfg, part.n)), vars(kind(cfg, part.n))
    for k, v in after.items():
        if not _same(before.get(k), v):
            setattr(part, k, v)


def _same(a: Any, b: Any) -> bool:
    """Equal values: arrays element by element, plain objects attribute by attribute."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and \
            a.shape == b.shape and bool(np.array_equal(a, b))
    if type(a) is not type(b):
        return False
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if hasattr(a, "__dict__") and type(a).__eq__ is object.__eq__:
        return _same(vars(a), vars(b))
    return bool(a == b)


class _ImpactTable:
    """Scheduled impacts as one array, a row each (sim.kernels' IMP_* columns), so that
    finding the active ones is one vector test and the compiled law reads them in one go."""

    def __init__(self) -> None:
        self.rows = np.zeros((0, kernels.IMP_WIDTH))
        self.last_end = -np.inf

    def add(self, impact: Impact, point_local: np.ndarray, force_c: np.ndarray) -> None:
        row = np.full(kernels.IMP_WIDTH, np.nan)  # the world force: NaN until it starts
        row[kernels.IMP_START] = impact.at
        row[kernels.IMP_END] = impact.at + impact.duration
        row[kernels.IMP_ID] = impact.id
        row[kernels.IMP_POINT:kernels.IMP_POINT + 3] = point_local  # S_r
        row[kernels.IMP_FORCE_C:kernels.IMP_FORCE_C + 3] = force_c  # S_c at the start
        self.rows = np.vstack([self.rows, row])
        self.last_end = float(self.end.max())

    @property
    def start(self) -> np.ndarray:
        return self.rows[:, kernels.IMP_START]

    @property
    def end(self) -> np.ndarray:
        return self.rows[:, kernels.IMP_END]

    @property
    def ids(self) -> np.ndarray:
        return self.rows[:, kernels.IMP_ID].astype(np.int64)

    @property
    def point_local(self) -> np.ndarray:
        return self.rows[:, kernels.IMP_POINT:kernels.IMP_POINT + 3]

    @property
    def force_c(self) -> np.ndarray:
        return self.rows[:, kernels.IMP_FORCE_C:kernels.IMP_FORCE_C + 3]

    @property
    def force_world(self) -> np.ndarray:
        return self.rows[:, kernels.IMP_FORCE_W:kernels.IMP_FORCE_W + 3]

    def active(self, t: float, dt: float) -> np.ndarray | None:
        """Indices of the impacts acting during the step that starts at ``t``, or None.
        A step acts over [t, t + dt); an impact covers the steps whose midpoint it covers."""
        if t >= self.last_end:
            return None
        mid = t + 0.5 * dt
        idx = np.flatnonzero((self.start <= mid) & (mid < self.end))
        return idx if len(idx) else None
