"""Virtual coupling: the proxy pushes the character and the handle feels the opposite,
limits hold, the coupling is passive (energy never grows in sustained contact; with a moving
handle the world gains at most the handle's work), and NaN never reaches MuJoCo."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from common.errors import ConfigError
from sim.config import load_sim_config
from sim.coupling import (
    CouplingConfig,
    HandleLimits,
    VirtualCoupling,
    coupling_config,
    load_coupling_config,
    proxies,
)
from sim.model import build_mjcf
from sim.world import World

FALCON = HandleLimits(max_force=8.9, max_stiffness=1500.0, max_damping=10.0)


def make(cc: CouplingConfig, limits: HandleLimits = FALCON, controller: bool = True):
    cfg = load_sim_config()
    cfg = replace(cfg, controller=replace(cfg.controller, enabled=controller))
    world = World(cfg, 1, proxies=proxies([cc]))
    return world, VirtualCoupling(world, [cc], [limits])


def mechanical_energy(world: World, cp: VirtualCoupling) -> float:
    """Kinetic + gravitational energy of the character, kinetic energy of the (weightless)
    proxy, and the energy stored in the coupling spring (J)."""
    ch = world.cfg.character
    v = world.data.qvel[:6]
    e = 0.5 * ch.mass * v[:3] @ v[:3] + 0.5 * np.sum(np.asarray(ch.inertia) * v[3:] ** 2)
    e += ch.mass * world.cfg.world.gravity * world.data.xpos[1, 1]
    _, vp = cp.proxy_state()
    e += 0.5 * cp.configs[0].proxy_mass * vp[0] @ vp[0]
    return float(e + cp.spring_energy()[0])


def lying_character(cc: CouplingConfig):
    """A passive character (controller off) lying face up under the proxy, at rest."""
    world, cp = make(cc, controller=False)
    d = world.data
    d.qpos[3:7] = [np.cos(-np.pi / 4), np.sin(-np.pi / 4), 0.0, 0.0]  # front (+z) -> up
    d.qpos[0:3] = [0.0, 0.16, 0.0]
    mujoco.mj_forward(world.model, d)
    for _ in range(1500):
        cp.step()
    return world, cp


def test_proxy_pushes_the_character_away_and_the_handle_feels_the_opposite():
    cc = CouplingConfig()  # offset 0.45 m in front of the chest, 10x scale
    world, cp = make(cc)
    r0 = world.state().r[0].copy()
    forces, contact = [], []
    for k in range(2000):
        t = k * world.dt
        z = -0.04 * min(t / 0.4, 1.0)  # push the grip 4 cm in: the proxy into the chest
        cp.set_handle(0, [0.0, 0.0, z], [0.0, 0.0, -0.1 if t < 0.4 else 0.0])
        forces.append(cp.step())
        if k % 20 == 0:
            contact.append(cp.contact_force_on(0))
    forces = np.array(forces)[:, 0]
    contact = np.array(contact)
    moved = world.state().r[0] - r0
    assert moved[2] < -0.05  # pushed backwards (-z), away from the handle
    pushing = np.linalg.norm(contact, axis=1) > 1.0
    assert pushing.sum() >= 5 and (contact[pushing, 2] < 0).all()
    felt = forces[::20][pushing]  # the handle's command while the proxy pushes the body
    assert (felt[:, 2] > 0).all()  # pushed back toward the user: the opposite direction
    assert np.linalg.norm(forces, axis=1).max() <= FALCON.max_force + 1e-9


def test_the_command_never_exceeds_max_force_and_felt_limits_hold():
    cc = CouplingConfig(stiffness=1e6, damping=1e4)
    world, cp = make(cc)
    gain = cc.force_scale * cc.scale
    assert cp.stiffness[0] * gain <= FALCON.max_stiffness + 1e-9
    assert cp.damping[0] * gain <= FALCON.max_damping + 1e-9
    assert cp.max_force[0] == pytest.approx(FALCON.max_force / cc.force_scale)
    peak = 0.0
    for k in range(600):  # jab far into the character, and wiggle
        cp.set_handle(0, [0.01 * np.sin(k / 20), 0.0, -0.09], [0.0, 0.0, 0.0])
        peak = max(peak, float(np.linalg.norm(cp.step()[0])))
    assert peak == pytest.approx(FALCON.max_force)  # saturated, never above
    # without device limits the world cap and the proxy's stability bound still hold
    world, cp = make(replace(cc, max_world_force=80.0), HandleLimits())
    assert cp.stiffness[0] <= 0.25 * cc.proxy_mass / world.dt**2
    assert cp.max_force[0] == 80.0


def test_energy_does_not_grow_over_10_s_of_sustained_contact():
    cc = CouplingConfig(offset=(0.0, 0.6, 0.0))
    world, cp = lying_character(cc)
    top = world.data.xpos[1, 1] + world.cfg.character.trunk_half_depth
    energy, contact = [], []
    for k in range(10_500):
        t = k * world.dt
        y = (top + cc.proxy_radius - 0.6) / cc.scale - 0.002 * min(t / 0.5, 1.0)  # press in
        cp.set_handle(0, [0.0, y, 0.0])
        cp.step()
        if k >= 500 and k % 50 == 0:
            energy.append(mechanical_energy(world, cp))
            contact.append(np.linalg.norm(cp.contact_force_on(0)))
    energy = np.array(energy)
    assert min(contact) > 50.0  # pressed the whole time
    assert energy.max() - energy[0] <= 1e-6 * abs(energy[0]) + 1e-6
    # at rest the handle gets exactly the opposite of what the proxy does to the body
    assert np.allclose(cp.device_force[0], -cc.force_scale * cp.contact_force_on(0), rtol=0.02,
                       atol=0.01)


def _wiggle(passivity: bool, with_velocity: bool = True, seconds: float = 3.0):
    """A handle shaking 1 cm at 3 Hz while pressed into the lying body, with no damping in
    the coupling: the sampled spring alone would create energy. Returns the energy balance
    E(t) - E(0) - W(t) every 25 steps (W: the work the handle did on the coupling), the
    observer's lowest value, and the coupling."""
    cc = CouplingConfig(offset=(0.0, 0.6, 0.0), damping=0.0, passivity=passivity)
    world, cp = lying_character(cc)
    top = world.data.xpos[1, 1] + world.cfg.character.trunk_half_depth
    y0 = (top + cc.proxy_radius - 0.6) / cc.scale - 0.002
    w = 2 * np.pi * 3
    for _ in range(1000):  # pressed in and at rest before the shaking starts
        cp.set_handle(0, [0.0, y0, 0.0], [0.0, 0.0, 0.0] if with_velocity else None)
        cp.step()
    e0 = mechanical_energy(world, cp)
    work, balance, lowest = 0.0, [], 0.0
    prev = cp.target[0].copy()
    for k in range(int(seconds / world.dt)):
        t = k * world.dt
        cp.set_handle(0, [0.0, y0 + 0.001 * np.sin(w * t), 0.0],
                      [0.0, 0.001 * w * np.cos(w * t), 0.0] if with_velocity else None)
        work += float(cp.force_world[0] @ (cp.target[0] - prev))  # what the handle put in
        prev = cp.target[0].copy()
        cp.step()
        if k % 25 == 0:
            balance.append(mechanical_energy(world, cp) - e0 - work)
        lowest = min(lowest, float(cp.observed_energy[0]))
    return np.array(balance), lowest, cp


@pytest.mark.parametrize("with_velocity", [True, False])
def test_a_moving_handle_gives_the_world_no_more_than_its_own_work(with_velocity):
    balance, lowest, cp = _wiggle(passivity=True, with_velocity=with_velocity)
    # the world never gains more than the handle's work: what is above zero is the energy
    # held in the soft contacts (not part of E), which swings with the force and never grows
    per_second = balance.reshape(3, -1).max(axis=1)
    assert per_second.max() <= 0.2 and per_second[-1] <= per_second[0]
    assert balance[-1] < 0  # in the end the contacts dissipated more than that
    assert lowest >= -0.01  # the coupling itself created (almost) nothing ...
    assert cp.dissipated_by_pc[0] > 1.0  # ... because the passivity controller removed it


def test_without_the_passivity_controller_the_sampled_spring_creates_energy():
    _, lowest, _ = _wiggle(passivity=False)
    assert lowest < -1.0  # J created by the coupling: what the controller removes above


def test_nan_never_reaches_mujoco():
    world, cp = make(CouplingConfig())
    for k in range(300):
        bad = [np.nan, 0.0, 0.0] if k % 3 == 0 else [0.0, np.inf, 0.0]
        cp.set_handle(0, bad if k % 2 else [0.0, 0.0, -0.02], [np.nan] * 3 if k % 5 == 0
                      else None)
        cp.step()
        assert np.isfinite(world.data.xfrc_applied).all()
        assert np.isfinite(cp.device_force).all()
    assert np.isfinite(world.data.qpos).all() and np.isfinite(world.data.qvel).all()
    cp.set_handle(0, [0.0, 0.0, 0.0], valid=False)
    assert not cp.active[0] and not cp.apply().any()


def test_a_released_proxy_comes_to_rest_and_feels_nothing():
    world, cp = make(CouplingConfig())
    for k in range(200):  # moving sideways at 0.2 m/s (2 m/s in the world)
        cp.set_handle(0, [0.0002 * k, 0.0, 0.0], [0.2, 0.0, 0.0])
        cp.step()
    assert np.linalg.norm(cp.proxy_state()[1][0]) > 1.0
    cp.release(0)
    for _ in range(500):
        assert not cp.step().any()
    assert np.linalg.norm(cp.proxy_state()[1][0]) < 1e-3


def test_the_world_without_proxies_is_unchanged_and_proxies_skip_the_floor():
    cfg = load_sim_config()
    assert build_mjcf(cfg, 3) == build_mjcf(cfg, 3, ())
    assert World(cfg, 2).layout.proxy_body.size == 0
    cc = CouplingConfig(offset=(0.0, 0.03, 2.0))  # the proxy's centre below its radius
    world, cp = make(cc)
    for _ in range(200):
        cp.set_handle(0, [0.0, -0.005, 0.0])  # the target is under the floor
        cp.step()
    assert cp.proxy_state()[0][0, 1] < 0.0  # it went through: no floor contact
    world, cp = make(replace(cc, collide_floor=True))
    for _ in range(200):
        cp.set_handle(0, [0.0, -0.005, 0.0])
        cp.step()
    assert cp.proxy_state()[0][0, 1] > 0.0


def test_coupling_config_files(tmp_path):
    cfg = load_coupling_config()  # configs/coupling.toml
    assert cfg == CouplingConfig()
    p = tmp_path / "c.toml"
    p.write_text("[coupling]\nscale = 5.0\nstifness = 3.0\n")
    with pytest.raises(ConfigError, match="stifness"):
        load_coupling_config(p)
    p.write_text("[coupling]\nscale = -1.0\n")
    with pytest.raises(ConfigError, match="scale"):
        load_coupling_config(p)
    from common.configfile import parse_toml_text

    sec = parse_toml_text("scale = 2.0\noffset = [1, 2, 3]\n", "inline")
    assert coupling_config(sec) == CouplingConfig(scale=2.0, offset=(1.0, 2.0, 3.0))
