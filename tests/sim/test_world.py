"""The simulation core: rigid-body mechanics, weak and strong pushes (steps, falls, stands
up), the sense of off-axis turns, push height, standing still, many characters, §4.1's θ."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from sim.config import load_sim_config
from sim.impacts import Impact
from sim.state import STATE_NAMES, rigid_body_angles
from sim.world import World

TWO_DEG = np.radians(2.0)


def test_impulse_on_a_free_body_matches_rigid_body_mechanics():
    cfg = load_sim_config()
    cfg = replace(
        cfg,
        world=replace(cfg.world, floor=False, gravity=0.0),
        controller=replace(cfg.controller, enabled=False),
    )
    world = World(cfg, 1)
    dt = world.dt
    imp = Impact(at=0.0, force=200.0, duration=dt, h=1.1, pos_deg=30.0, dir_deg=20.0)
    world.schedule_impact(imp)
    s0 = world.state()
    world.step()
    point_world = world.applied_point[0].copy()
    force_world = world.applied_force[0].copy()
    for _ in range(5):
        world.step()
    s1 = world.state()
    impulse = force_world * dt
    mass = cfg.character.mass
    inertia = np.diag(cfg.character.inertia)
    dv = s1.rdot[0] - s0.rdot[0]
    dw = s1.omega[0] - s0.omega[0]
    expected_dv = impulse / mass
    expected_dw = np.linalg.solve(inertia, np.cross(point_world - s0.r[0], impulse))
    assert np.linalg.norm(impulse) > 0.19
    np.testing.assert_allclose(dv, expected_dv, rtol=0.01, atol=1e-3 * np.abs(expected_dv).max())
    np.testing.assert_allclose(dw, expected_dw, rtol=0.01, atol=1e-3 * np.abs(expected_dw).max())


def test_weak_push_steps_with_it_and_comes_to_rest(paper_runs):
    tr = paper_runs["weak_front"]
    assert set(tr.state) == {"upright"}
    # The push points along -z (straight back): the net displacement follows it.
    d = tr.r[-1] - tr.r[0]
    assert np.hypot(d[0], d[2]) > 0.01
    angle = np.degrees(np.arctan2(abs(d[0]), -d[2]))
    assert d[2] < 0 and angle < 25.0
    # Back to rest within 4 s of the push.
    after = tr.t >= 0.6 + 4.0
    assert np.all(np.abs(tr.theta[after][:, [0, 2]]) < TWO_DEG)
    assert np.all(tr.speed[after] < 0.05)


def test_strong_push_falls_lies_stands_up_and_ends_upright(paper_runs):
    tr = paper_runs["strong_front"]
    order = [s for i, s in enumerate(tr.state) if i == 0 or s != tr.state[i - 1]]
    assert order[:5] == ["upright", "falling", "fallen", "standing_up", "upright"], order
    first_upright_again = tr.t[tr.state.index("standing_up"):][
        [s == "upright" for s in tr.state[tr.state.index("standing_up"):]]
    ][0]
    assert first_upright_again < 0.5 + 12.0
    assert tr.state[-1] == "upright"
    # It fell backward (face up: theta_z toward -90 deg) as the push says.
    assert tr.theta[:, 2].min() < np.radians(-70.0)


def test_off_axis_push_turns_it_in_the_sense_of_the_torque(paper_runs):
    # dir = +45 deg turns the force toward the character's right at the chest front, so the
    # torque about +y is negative: a clockwise turn seen from above, which increases theta_y.
    # (A strong push falls; its turn is judged where the trunk lands, in test_reactions.py.)
    plus = paper_runs["weak_turn_plus"].theta[-1, 1]
    minus = paper_runs["weak_turn_minus"].theta[-1, 1]
    assert plus > np.radians(0.5), plus
    assert minus < -np.radians(0.5), minus
    assert np.isclose(plus, -minus, rtol=0.05)


def test_peak_tilt_grows_with_push_height_and_reverses_below_the_com(paper_runs, push_heights):
    com = load_sim_config().character.com_height
    # The push is backward: above the centre of mass it tips the body back (theta_z < 0).
    signed_peak = []
    for h in push_heights:
        th = paper_runs[f"height_{h}"].theta[:, 2]
        signed_peak.append(th[np.argmax(np.abs(th))])
    back_tilt = -np.array(signed_peak)
    by_height = dict(zip(push_heights, np.degrees(back_tilt), strict=True))
    assert np.all(np.diff(back_tilt) > 0), by_height
    below = [b for h, b in zip(push_heights, back_tilt, strict=True) if h < com - 0.3]
    assert below and all(b < 0 for b in below)  # tilts forward: the other way
    assert back_tilt[-1] > 0


def test_left_alone_for_a_minute_it_stays_upright_and_still():
    world = World(load_sim_config(), 1)
    r0 = world.state().r[0].copy()
    for _ in range(60):
        world.run(1.0)
        s = world.state()
        assert s.state[0] == STATE_NAMES.index("upright")
        assert np.isfinite(s.r).all() and np.isfinite(s.theta).all()
        assert np.isfinite(world.data.qacc).all()
    drift = s.r[0] - r0
    assert np.hypot(drift[0], drift[2]) < 0.01


def test_hundred_characters_each_react_only_to_their_own_impacts(isolated_config):
    cfg = isolated_config
    world = World(cfg, 100)
    pushed = {7: "weak", 42: "strong", 93: "weak"}
    for i, preset in pushed.items():
        force = cfg.impacts.weak if preset == "weak" else cfg.impacts.strong
        world.schedule_impact(Impact(0.2, force, 0.1, 1.0, 0.0, 0.0, id=i))
    r0 = world.state().r.copy()
    fell = np.zeros(100, dtype=bool)
    for _ in range(1500):
        world.step()
        fell |= world.controller.state != STATE_NAMES.index("upright")
    s = world.state()
    moved = np.linalg.norm((s.r - r0)[:, [0, 2]], axis=1)
    others = np.setdiff1d(np.arange(100), list(pushed))
    assert np.all(moved[list(pushed)] > 0.02)
    assert np.all(moved[others] < 1e-4)
    assert np.flatnonzero(fell).tolist() == [42]


def test_theta_follows_section_4_1():
    # A body turned by psi about the vertical, then leaning forward by a about its left axis.
    psi, a = np.radians(30.0), np.radians(20.0)
    yaw = np.array([np.cos(psi / 2), 0.0, np.sin(psi / 2), 0.0])
    lean = np.array([np.cos(a / 2), np.sin(a / 2), 0.0, 0.0])  # about body x: forward tilt
    q = np.empty(4)
    mujoco.mju_mulQuat(q, yaw, lean)
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, q)
    rot = rot.reshape(1, 3, 3)
    theta, *_ = rigid_body_angles(rot, q[None], np.zeros((1, 3)))
    e_yr = rot[0, :, 1]
    e_zc = np.array([np.sin(psi), 0.0, np.cos(psi)])
    e_xc = np.cross([0.0, 1.0, 0.0], e_zc)
    assert np.isclose(np.sin(theta[0, 0]), e_yr @ e_xc, atol=1e-12)
    assert np.isclose(np.sin(theta[0, 2]), e_yr @ e_zc, atol=1e-12)
    assert np.isclose(theta[0, 2], a)
    # A counter-clockwise turn seen from above (psi > 0) is a negative theta_y.
    assert np.isclose(theta[0, 1], -psi)


def test_a_force_mujoco_cannot_integrate_stops_the_world_instead_of_resetting_it(tmp_path,
                                                                                  monkeypatch):
    """Issue 12: a 1e12 N push made MuJoCo warn "Nan, Inf or huge value in QACC", reset the
    world to t = 0 and go on ("upright, fell 0x"); and it wrote MUJOCO_LOG.TXT into the
    working directory. Now the step raises one line naming the time, the character and the
    force, and nothing is written."""
    from sim.world import UnstableSimulation

    monkeypatch.chdir(tmp_path)
    cfg = load_sim_config()
    world = World(cfg, 2)
    world.schedule_impact(Impact(0.05, 1e12, 0.1, 1.0, 0.0, 0.0, id=1))
    with pytest.raises(UnstableSimulation, match=r"^t = 0\.050 s: character 1 \(external "
                       r"force 1e\+12 N\): MuJoCo: Nan, Inf or huge value in QACC at DOF 8"):
        world.run(0.2)
    assert list(tmp_path.iterdir()) == []


def test_a_placed_turned_character_reacts_like_the_grid_one_turned(isolated_config):
    # Two characters take the same push in their own frame; one stands on the grid facing +z,
    # the other is placed elsewhere and turned by 120 degrees. The floor is the same
    # everywhere, so the second one's motion is the first one's, moved and turned.
    world = World(isolated_config, 2)
    heading = np.radians(120.0)  # theta_y: clockwise seen from above
    world.place([1], np.array([[3.0, isolated_config.character.com_height, -2.0]]), [heading])
    s0 = world.state()
    assert np.allclose(s0.theta[1], [0.0, heading, 0.0]) and np.allclose(s0.r[1, [0, 2]],
                                                                        [3.0, -2.0])
    for i in (0, 1):
        world.schedule_impact(Impact(0.2, 300.0, 0.1, 1.0, 30.0, 10.0, id=i))
    for _ in range(1500):
        world.step()
    s = world.state()
    d0, d1 = s.r[0] - s0.r[0], s.r[1] - s0.r[1]
    c, sn = np.cos(-heading), np.sin(-heading)  # psi = -theta_y, counter-clockwise
    turned = np.array([c * d0[0] + sn * d0[2], d0[1], -sn * d0[0] + c * d0[2]])
    assert np.linalg.norm(d0[[0, 2]]) > 0.05
    assert np.allclose(d1, turned, atol=2e-3)
    assert abs((s.theta[1, 1] - heading) - s.theta[0, 1]) < 1e-2


def test_the_normal_force_is_measured_from_the_floor_contacts():
    """f_N is what MuJoCo's floor contacts carry, not M g: it grows under a downward push
    and vanishes in the air; α is where it acts, under the feet."""
    cfg = load_sim_config()
    world = World(cfg, 2)
    world.run(0.5)
    weight = cfg.character.mass * cfg.world.gravity
    support = world.support()
    np.testing.assert_allclose(support.normal, weight, rtol=0.01)
    np.testing.assert_allclose(support.point[:, ::2], world.state().r[:, ::2], atol=1e-3)
    world.set_external_force([0], [[0.0, -200.0, 0.0]], world.state().r[:1])
    world.run(0.2)
    support = world.support()
    np.testing.assert_allclose(support.normal, [weight + 200.0, weight], rtol=0.01)
    world.set_external_force([1], [[0.0, 2.0 * weight, 0.0]], world.state().r[1:])
    world.run(0.3)
    assert world.support().normal[1] == 0.0
