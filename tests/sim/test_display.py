"""The display layers (sim/display.py): their config, the public API, the two-bone IK and the
stride calibration (their behaviour over the Figure 9 grid: test_display_grid.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from common import rotations as rot
from common.configfile import CONFIG_DIR, load_toml, parse_toml_text
from common.errors import ConfigError
from common.settings import file_keys
from sim import ik
from sim.config import load_sim_config
from sim.display import (
    LAYERS,
    PLANTED,
    BodyFrame,
    Display,
    DisplayConfig,
    calibrate_cycles,
    display_config,
    load_display_config,
)
from sim.impacts import Impact
from sim.interpolation import PoseSpace
from sim.keyframes import load_keyframe_set
from sim.skeleton import point_positions, rest_quats, world_pose
from sim.world import World


@pytest.fixture(scope="module")
def space():
    return PoseSpace(load_keyframe_set())


@pytest.fixture(scope="module")
def pushed():
    """A weak and a strong push to the chest and a strong one from the side, 5 s at 100 Hz:
    the frames the display reads."""
    cfg = load_sim_config()
    cfg = replace(cfg, world=replace(cfg.world, spacing=8.0, character_contacts=False))
    world = World(cfg, 3)
    for i, (force, pos) in enumerate([(cfg.impacts.weak, 0.0), (cfg.impacts.strong, 0.0),
                                      (cfg.impacts.strong, 90.0)]):
        world.schedule_impact(Impact(at=0.3, force=force, duration=0.1, h=1.0, pos_deg=pos,
                                     dir_deg=0.0, id=i))
    frames = []
    for k in range(501):
        if k:
            world.run(0.01)
        frames.append(BodyFrame.from_state(world.state(), world.applied_force.copy(),
                                           world.applied_point.copy()))
    return frames


def test_the_declared_defaults_are_those_of_configs_display_toml():
    assert replace(load_display_config(), source="") == replace(DisplayConfig(), source="")
    root = load_toml(CONFIG_DIR / "display.toml")
    for name, cls in LAYERS.items():  # the file documents every setting
        assert set(root.data[name]) == set(file_keys(cls)), name


def test_a_partial_file_keeps_the_other_defaults_and_bad_keys_are_refused():
    cfg = display_config(parse_toml_text("[feet]\nmax_twist_deg = 20\n", "my.toml"))
    assert cfg.feet == replace(DisplayConfig().feet, max_twist=math.radians(20.0))
    assert cfg.flinch == DisplayConfig().flinch
    with pytest.raises(ConfigError, match=r"my.toml: \[flinch\] gian: unknown key"):
        display_config(parse_toml_text("[flinch]\ngian = 3\n", "my.toml"))
    with pytest.raises(ConfigError, match=r"\[feet\] lift_height = 0.01: must be >= "):
        display_config(parse_toml_text("[feet]\nlift_height = 0.01\n", "my.toml"))


def test_the_displayed_pose_names_its_points_and_splits_and_joins(space, pushed):
    display = Display(space, 3)
    for f in pushed[:50]:
        pose = display.update(f)
    skel = space.kset.skeleton
    names = pose.point_names
    assert names[:skel.n_joints] == skel.names
    assert {"heel_l", "toe_tip_l", "heel_r", "toe_tip_r", "hand_tip_l", "hand_tip_r"} <= set(
        names)
    assert pose.points.shape == (3, len(names), 3) and pose.limb_names == [
        "foot_l", "foot_r", "hand_l", "hand_r"]
    np.testing.assert_allclose(pose.joints()[..., :3, 3], pose.world_p)
    np.testing.assert_allclose(pose.points, point_positions(skel, pose.world_r, pose.world_p),
                               atol=1e-12)  # points on the floor: y is 0 to rounding
    back = type(pose).join([pose.take(slice(0, 1)), pose.take(slice(1, 3))])
    for a, b in zip((back.points, back.local, back.planted), (pose.points, pose.local,
                                                              pose.planted), strict=True):
        np.testing.assert_array_equal(a, b)


def test_two_bone_ik_reaches_and_bends_knees_forward_only():
    skel = load_keyframe_set().skeleton
    leg = next(k for k, lb in enumerate(skel.limbs) if lb.name == "foot_l")
    lb = skel.limbs[leg]
    q = rest_quats(skel, 3)
    q[1, lb.mid] = rot.from_euler_xyz(np.array([30.0, 0.0, 0.0]))  # a bent knee
    q[2, lb.mid] = rot.from_euler_xyz(np.array([-5.0, 0.0, 0.0]))  # slightly hyperextended
    ident = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    root = np.tile([0.0, 0.8, 0.0], (3, 1))
    wr, wp = world_pose(skel, ident, root, q)
    target = wp[:, lb.end] + np.array([0.0, 0.12, 0.05])  # up and forward: the knee must bend
    rows = np.array([[n, leg] for n in range(3)])
    out = ik.solve(skel, skel.limbs, q, wr, wp, rows, target)
    wr2, wp2 = world_pose(skel, ident, root, out)
    np.testing.assert_allclose(wp2[:, lb.end], target, atol=1e-4)
    knee = rot.to_euler_xyz(out[:, lb.mid])
    assert (knee[:, 0] > 20.0).all()  # bent the way a knee bends, whatever it was before
    untouched = [j for j in range(skel.n_joints) if j not in (lb.upper, lb.mid)]
    np.testing.assert_array_equal(out[:, untouched], q[:, untouched])
    # out of reach: straight, pointing at the target
    far = wp[:, lb.upper] + np.array([0.0, -2.0, 0.0])
    out = ik.solve(skel, skel.limbs, q, wr, wp, rows, far)
    _, wp3 = world_pose(skel, ident, root, out)
    d = wp3[:, lb.end] - wp3[:, lb.upper]
    assert np.allclose(d[:, [0, 2]] / np.linalg.norm(d, axis=1, keepdims=True), 0.0,
                       atol=0.03)


def test_calibrated_cycles_cover_the_ground_their_stance_foot_travels(space):
    side, front = calibrate_cycles(space)
    for cyc in (side, front):
        assert cyc is not None and 0.1 < cyc.map.stride < 1.5
        assert np.all(np.diff(cyc.map.u) > 0) and np.all(np.diff(cyc.map.phase) > 0)
        share = cyc.stance.mean(axis=0)  # each foot carries the body about half the cycle
        assert np.all((share > 0.35) & (share < 0.65))
    # the walk: the stance foot's speed under the body is the ground speed at every phase
    kset = space.kset
    d = kset.dim("d_z")
    u = np.linspace(0.0, 1.0, 401)[:-1]
    phase = front.map(u)
    q = np.tile(kset.hub, (len(u), 1))
    q[:, d] = phase
    _, wp = world_pose(kset.skeleton, np.tile([1.0, 0, 0, 0], (len(u), 1)),
                       np.zeros((len(u), 3)), space.pose_in(q, front.behavior))
    feet = [lb.end for lb in kset.skeleton.limbs if lb.kind == "foot"]
    foot = np.argmax(front.stance_at(phase), axis=1)  # the stance foot at each phase
    z = wp[np.arange(len(u)), np.array(feet)[foot], 2]
    same = foot[1:] == foot[:-1]
    travel = -np.diff(z)[same] / np.diff(u)[same] / front.map.stride
    assert np.median(travel) == pytest.approx(1.0, abs=0.05)


def test_a_planted_knee_straightening_at_full_stretch_keeps_to_the_speed_limit(space):
    """Near full stretch the IK's knee angle runs away for a millimetre of reach: a planted
    knee asked to straighten faster than max_joint_speed turns at the limit, its ankle drawn
    along the leg a few millimetres short of the lock, the foot turned as it was."""
    skel = space.kset.skeleton
    display = Display(space, 1, load_display_config())
    leg = next(k for k, lb in enumerate(skel.limbs) if lb.name == "foot_l")
    lb = skel.limbs[leg]
    prev = rest_quats(skel, 1)
    prev[0, lb.mid] = rot.from_euler_xyz(np.array([20.0, 0.0, 0.0]))
    local = prev.copy()
    local[0, lb.mid] = rot.from_euler_xyz(np.array([3.0, 0.0, 0.0]))  # what the lock asks
    ident, root = np.array([[1.0, 0.0, 0.0, 0.0]]), np.array([[0.0, 0.9, 0.0]])
    wr, wp = world_pose(skel, ident, root, local)
    dt = 0.01
    most = math.degrees(display.cfg.limits.max_joint_speed * dt)
    free = display._ease_planted(dt, 1.0, local, prev, ident, root, wr, wp, None)
    np.testing.assert_array_equal(free[0], local)  # not planted: the IK keeps its way
    display.mode[0, leg] = PLANTED
    out, wr2, wp2 = display._ease_planted(dt, 1.0, local, prev, ident, root, wr, wp, None)
    turned = math.degrees(rot.angle_between(out[0, lb.mid], prev[0, lb.mid]))
    assert most - 0.1 <= turned <= most + 0.1, (turned, most)
    short = np.linalg.norm(wp2[0, lb.end] - wp[0, lb.end])
    assert 0.0005 < short < 0.01, short
    np.testing.assert_allclose(wr2[0, lb.end], wr[0, lb.end], atol=1e-9)
