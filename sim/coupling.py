"""Virtual coupling: haptic handles drive proxy bodies in the world, and feel them back.

Each handle has a proxy, a weightless sphere in the MuJoCo model (``World(cfg, n,
proxies=coupling.proxies(configs))``). The handle's position, mapped into the world by its
config (``x_w = offset + scale * p``), pulls the proxy through a spring-damper

    F = k (x_w - p_proxy) + b (v_w - v_proxy),

applied to the proxy every step (v_w: the handle's velocity, mapped the same way, or, when
the handle gives none, the rate of its mapped position since the last step). MuJoCo
resolves the proxy's contacts with characters and objects, so the proxy stops at a body
and the spring stretches: that force pushes the body and, with opposite sign and scaled
(``-force_scale * F``), is the force command for the handle
(``VirtualCoupling.device_force``), in the handle's own (mounted) frame.

Limits (a CHAI3D-style device spec, given as :class:`HandleLimits`): the stiffness felt at
the handle, ``force_scale * scale * k``, stays below ``max_stiffness``, likewise for the
damping, and ``|F| <= max_force / force_scale`` so the command never exceeds ``max_force``;
k and b are also kept where the explicit spring on the proxy is stable at the world's dt.

Passivity: clamping the force magnitude of a spring-damper keeps it passive in continuous
time (the saturated spring is conservative, and the clamp is monotone). Sampling is what
can create energy. A passivity observer (Hannaford and Ryu, 2002) watches the coupling as
a two-port: the energy that flowed in, the sum of F . (d(k+1) - d(k)) with d the spring's
stretch, minus the change of the spring's stored energy, must not go negative. When it
does, the passivity controller adds damping on the relative velocity for the next step,
sized to dissipate exactly that deficit (bounded for stability). So the
coupling never gives the proxy, the bodies it touches and the handle more energy than it
received.

A handle whose sample is invalid or not finite is released: its proxy is only damped to
rest and the handle gets zero force. Nothing non-finite ever reaches MuJoCo.

sim/ knows nothing about devices: positions and velocities come in as arrays; the wiring
to real devices lives in ``interact/haptics.py``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.configfile import Section, load_toml, resolve_config
from common.settings import read_settings, setting
from sim.model import ProxyBody
from sim.world import World

DEFAULT_COUPLING_CONFIG = "coupling.toml"
# explicit spring/damper on a proxy of mass m at step dt: k <= K_STABLE m/dt^2, b <= B_STABLE m/dt
K_STABLE, B_STABLE = 0.25, 0.5
RELEASED_DRAG = 20.0  # 1/s: a released proxy's velocity decays with this rate


@dataclass(frozen=True)
class CouplingConfig:
    """How one handle maps into the world and how hard it couples (SI units, world side)."""

    scale: float = setting(10.0, min=0.0, min_exclusive=True, doc="world metres per device metre")
    offset: tuple[float, float, float] = setting((0.0, 1.1, 0.45), unit="m",
                                                 doc="world position of the device origin")
    stiffness: float = setting(5000.0, min=0.0, unit="N/m",
                               doc="world spring (lowered to the handle's limits)")
    damping: float = setting(40.0, min=0.0, unit="N s/m")
    force_scale: float = setting(0.02, min=0.0, doc="device newtons per world newton")
    max_world_force: float = setting(500.0, min=0.0, unit="N",
                                     doc="a cap even for handles without a force limit")
    proxy_radius: float = setting(0.06, min=0.001, unit="m")
    proxy_mass: float = setting(0.5, min=0.0, min_exclusive=True, unit="kg")
    proxy_friction: float = setting(0.3, min=0.0)
    collide_floor: bool = setting(False, doc="the proxy touches the floor")
    passivity: bool = setting(True, doc="the passivity observer/controller")

    def proxy(self) -> ProxyBody:
        return ProxyBody(radius=self.proxy_radius, mass=self.proxy_mass, position=self.offset,
                         friction=self.proxy_friction, collide_floor=self.collide_floor)


@dataclass(frozen=True)
class HandleLimits:
    """What the handle can render (its DeviceSpec): None = no limit known."""

    max_force: float | None = None  # N
    max_stiffness: float | None = None  # N/m
    max_damping: float | None = None  # N s/m


def proxies(configs: Sequence[CouplingConfig]) -> tuple[ProxyBody, ...]:
    """The proxy bodies to build the world with, one per handle."""
    return tuple(c.proxy() for c in configs)


def coupling_config(sec: Section, base: CouplingConfig | None = None) -> CouplingConfig:
    """A ``[coupling]``-style table; missing keys take those of ``base`` (the defaults)."""
    return read_settings(CouplingConfig, sec, base)


def load_coupling_config(path: str | Path | None = None) -> CouplingConfig:
    """``[coupling]`` of a TOML file (configs/coupling.toml by default)."""
    root = load_toml(resolve_config(path, DEFAULT_COUPLING_CONFIG))
    cfg = coupling_config(root.table("coupling"))
    root.check_unknown()
    return cfg


class VirtualCoupling:
    """Spring-damper couplings between H handles and their proxies in ``world``.

    Per tick: :meth:`set_handle` for each handle (its newest sample), then :meth:`step`
    (or :meth:`apply` before your own ``world.step()``); send :attr:`device_force` [i] to
    handle i.
    """

    def __init__(self, world: World, configs: Sequence[CouplingConfig],
                 limits: Sequence[HandleLimits] | None = None) -> None:
        ids = world.layout.proxy_body
        h = len(configs)
        if len(ids) != h:
            raise ValueError(f"the world has {len(ids)} proxies for {h} couplings: build it "
                             "with World(cfg, n, proxies=sim.coupling.proxies(configs))")
        limits = list(limits) if limits is not None else [HandleLimits()] * h
        if len(limits) != h:
            raise ValueError(f"{len(limits)} handle limits for {h} couplings")
        self.world = world
        self.configs = tuple(configs)
        self.limits = tuple(limits)
        self.ids = ids
        m = world.model
        dt = world.dt
        jnt = m.body_jntadr[ids]
        self._qadr = m.jnt_qposadr[jnt]
        self._vadr = m.jnt_dofadr[jnt]
        self.scale = np.array([c.scale for c in configs], float)
        self.offset = np.array([c.offset for c in configs], float).reshape(h, 3)
        self.force_scale = np.array([c.force_scale for c in configs], float)
        mass = np.array([c.proxy_mass for c in configs], float)
        gain = self.force_scale * self.scale  # device N/m per world N/m
        self.stiffness = np.array([_limited(c.stiffness, lim.max_stiffness, g)
                                   for c, lim, g in zip(configs, limits, gain, strict=True)])
        self.stiffness = np.minimum(self.stiffness, K_STABLE * mass / dt**2)
        self.damping = np.array([_limited(c.damping, lim.max_damping, g)
                                 for c, lim, g in zip(configs, limits, gain, strict=True)])
        self.damping = np.minimum(self.damping, B_STABLE * mass / dt)
        self.max_force = np.array([min(c.max_world_force, lim.max_force / fs if lim.max_force
                                       is not None and fs > 0 else np.inf)
                                   for c, lim, fs in zip(configs, limits, self.force_scale,
                                                         strict=True)])
        self.max_force = np.minimum(self.max_force, 1e9)  # finite: keeps the energy finite
        self.passivity = np.array([c.passivity for c in configs])
        self._pc_max = B_STABLE * mass / dt  # the passivity controller's damping bound
        self._drag = RELEASED_DRAG * mass
        self.target = self.offset.copy()
        self.target_velocity = np.zeros((h, 3))
        self._has_velocity = np.zeros(h, bool)
        self.active = np.zeros(h, bool)
        self.force_world = np.zeros((h, 3))  # last coupling force on each proxy
        self.device_force = np.zeros((h, 3))  # last command for each handle (its frame)
        self.observed_energy = np.zeros(h)  # the passivity observer (J), >= 0 when passive
        self.dissipated_by_pc = np.zeros(h)  # J the passivity controller removed
        self._prev_delta = np.zeros((h, 3))
        self._stored = np.zeros(h)
        with np.errstate(divide="ignore"):
            self._r_sat = np.where(self.stiffness > 0, self.max_force / self.stiffness, np.inf)
        self._prev_target = self.target.copy()
        self._was_active = np.zeros(h, bool)
        self._pc_damping = np.zeros(h)
        self._pc_velocity = np.zeros((h, 3))

    # ------------------------------------------------------------------ inputs
    def set_handle(self, i: int, position: Sequence[float], velocity: Sequence[float] | None
                   = None, valid: bool = True) -> None:
        """The handle's position (m, its frame) and velocity (m/s, optional). An invalid or
        non-finite sample releases the coupling until a good one comes."""
        p = np.asarray(position, float).reshape(3)
        v = None if velocity is None else np.asarray(velocity, float).reshape(3)
        if not valid or not np.isfinite(p).all() or (v is not None and
                                                     not np.isfinite(v).all()):
            self.release(i)
            return
        self.target[i] = self.offset[i] + self.scale[i] * p
        self.target_velocity[i] = 0.0 if v is None else self.scale[i] * v
        self._has_velocity[i] = v is not None
        self.active[i] = True

    def release(self, i: int) -> None:
        """Detach handle i (disconnected, invalid): zero force, its proxy drifts to rest."""
        self.active[i] = False
        self.device_force[i] = 0.0

    # ------------------------------------------------------------------ the tick
    def proxy_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Proxy positions and linear velocities (H, 3), world frame."""
        d = self.world.data
        q = d.qpos[self._qadr[:, None] + np.arange(3)]
        v = d.qvel[self._vadr[:, None] + np.arange(3)]
        return q, v

    def spring_energy(self, delta: np.ndarray | None = None) -> np.ndarray:
        """Energy stored in each coupling spring (J): the potential of the force-limited
        spring, k |d|^2 / 2 up to the limit, then linear."""
        if delta is None:
            p, _ = self.proxy_state()
            delta = self.target - p
        r = np.sqrt(np.einsum("ij,ij->i", delta, delta))
        r_sat = self._r_sat
        energy = 0.5 * self.stiffness * np.minimum(r, r_sat) ** 2
        energy += np.where(r > r_sat, self.max_force * (r - np.minimum(r, r_sat)), 0.0)
        return np.where(self.active, energy, 0.0)

    def apply(self) -> np.ndarray:
        """Compute the coupling forces from the current state, put them on the proxies
        (``xfrc_applied``) and return the handles' force commands (H, 3)."""
        p, v = self.proxy_state()
        delta = self.target - p
        on = self.active
        both = on & self._was_active
        # a handle that gives no velocity: the target's own rate since the last step
        moved = np.where(both[:, None], (self.target - self._prev_target) / self.world.dt, 0.0)
        v_h = np.where(self._has_velocity[:, None], self.target_velocity, moved)
        rel_v = v_h - v
        # the observer: energy in during the last step minus the change of stored energy
        stored_now = self.spring_energy(delta)
        if both.any():
            work = np.einsum("ij,ij->i", self.force_world, delta - self._prev_delta)
            stored = stored_now - self._stored
            self.observed_energy = np.where(both, self.observed_energy + work - stored,
                                            self.observed_energy)
            step = delta - self._prev_delta
            self.dissipated_by_pc += np.where(both, self._pc_damping * np.einsum(
                "ij,ij->i", self._pc_velocity, step), 0.0)
        self.observed_energy = np.where(on & ~self._was_active, 0.0, self.observed_energy)
        force = self.stiffness[:, None] * delta + self.damping[:, None] * rel_v
        # the controller: more damping on the relative velocity, sized to dissipate the
        # observed deficit over the next step (a damper: it can only take energy out)
        speed2 = np.einsum("ij,ij->i", rel_v, rel_v)
        deficit = np.where(self.passivity & on, np.maximum(-self.observed_energy, 0.0), 0.0)
        moving = (deficit > 0) & (speed2 > 1e-12)
        alpha = np.where(moving, deficit / (self.world.dt * np.maximum(speed2, 1e-12)), 0.0)
        alpha = np.minimum(alpha, self._pc_max)
        self._pc_damping = alpha
        self._pc_velocity = rel_v
        force += alpha[:, None] * rel_v
        norm = np.linalg.norm(force, axis=1)
        over = norm > self.max_force
        force[over] *= (self.max_force[over] / norm[over])[:, None]
        force = np.where(on[:, None], force, -self._drag[:, None] * v)
        force = np.where(np.isfinite(force), force, 0.0)  # NaN never reaches MuJoCo
        self.world.data.xfrc_applied[self.ids, :3] = force
        self.world.data.xfrc_applied[self.ids, 3:] = 0.0
        self.force_world = np.where(on[:, None], force, 0.0)
        self.device_force = -self.force_scale[:, None] * self.force_world
        self._prev_delta = delta
        self._stored = stored_now
        self._prev_target = self.target.copy()
        self._was_active = on.copy()
        return self.device_force.copy()

    def step(self) -> np.ndarray:
        """:meth:`apply`, then one world step; returns the handles' force commands."""
        forces = self.apply()
        self.world.step()
        return forces

    def contact_force_on(self, i: int) -> np.ndarray:
        """Total contact force (world, N) that proxy i exerts on the bodies it touches."""
        import mujoco

        m, d = self.world.model, self.world.data
        gid = m.body_geomadr[self.ids[i]]
        total = np.zeros(3)
        wrench = np.zeros(6)
        for c in range(d.ncon):
            con = d.contact[c]
            if gid not in (con.geom1, con.geom2):
                continue
            mujoco.mj_contactForce(m, d, c, wrench)
            f = con.frame.reshape(3, 3).T @ wrench[:3]  # contact frame -> world
            total += f if con.geom1 == gid else -f  # the force on geom2 from geom1
        return total


def _limited(value: float, device_limit: float | None, gain: float) -> float:
    """A world-side gain kept so that the device feels at most ``device_limit``."""
    if device_limit is None or gain <= 0:
        return value
    return min(value, device_limit / gain)
