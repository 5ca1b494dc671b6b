"""The pose function on Q: exact at keyframes, continuous, periodic, quaternion-correct, and
combining animations on different lines (paper §5.1)."""

from __future__ import annotations

import numpy as np
import pytest

from common import rotations as rot
from sim.interpolation import PoseSpace
from sim.keyframes import load_keyframe_set

from .test_keyframes_set import HEADER, WALK, write_set


def point(kset, **coords):
    q = kset.hub.copy()
    for name, value in coords.items():
        q[kset.dim(name)] = value
    return q


def max_angle_deg(a, b):
    return float(np.degrees(rot.angle_between(a, b)).max())


def test_exact_at_every_keyframe_of_the_default_set(kset, space):
    keys = kset.keyframes
    got = space.pose(np.stack([k.coords for k in keys]), np.array([k.b for k in keys]))
    want = np.stack([k.quats for k in keys])
    dots = np.abs(np.sum(got * want, axis=-1))
    assert dots.min() > 0.9999
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), 1.0, atol=1e-12)


def test_periodic_dimensions_wrap_without_a_jump(kset, space):
    for b in range(len(kset.behaviors)):
        for context in ({}, {"theta_z": 0.5}, {"theta_x": -0.4, "d_x": 0.3}):
            for d in ("d_x", "d_z"):
                end = point(kset, **{**context, d: 0.999})
                start = point(kset, **{**context, d: 0.0})
                assert max_angle_deg(space.pose(end[None], b), space.pose(start[None], b)) < 0.5
    for context in ({}, {"theta_z": 0.3, "d_z": 0.6}):
        plus = point(kset, **context, theta_x=np.pi)
        minus = point(kset, **context, theta_x=-np.pi)
        assert max_angle_deg(space.pose(plus[None], 0), space.pose(minus[None], 0)) < 1e-6
    # ... and a cycle is not constant: the walk really moves in between
    mid = point(kset, d_z=0.25)
    assert max_angle_deg(space.pose(mid[None], 0), space.pose(kset.hub[None], 0)) > 10


def test_continuous_along_lines_through_the_whole_space(kset, space):
    rng = np.random.default_rng(7)
    for _ in range(40):
        q0 = np.array([rng.uniform(d.lo, d.hi) for d in kset.dims])
        d = int(rng.integers(len(kset.dims)))
        dim = kset.dims[d]
        s = np.linspace(dim.lo, dim.hi, 4001)
        q = np.repeat(q0[None], len(s), axis=0)
        q[:, d] = s
        poses = space.pose(q, int(rng.integers(len(kset.behaviors))))
        # a jump would show as one large step; 4000 steps across the range stay small
        assert max_angle_deg(poses[1:], poses[:-1]) < 1.5, (q0, dim.name)


def test_walking_while_tilting_combines_both_animations(kset, space):
    skel = kset.skeleton
    walk_d, fall_deg = 0.125, 35.0
    walk_pose = space.pose(point(kset, d_z=walk_d)[None], 0)[0]
    fall_pose = space.pose(point(kset, d_z=0.25, theta_z=np.radians(fall_deg))[None], 0)[0]
    between = space.pose(point(kset, d_z=walk_d, theta_z=np.radians(fall_deg))[None], 0)[0]
    assert max_angle_deg(between, walk_pose) > 10 and max_angle_deg(between, fall_pose) > 5
    # a combination, not an average: the arms reach out as in the fall, the right leg swings as
    # in the walk (its swing knee is bent, the fall's right knee at that tilt is not as much)
    arms = [skel.index(n) for n in ("shoulder_l", "shoulder_r")]
    assert max_angle_deg(between[arms], fall_pose[arms]) < max_angle_deg(between[arms],
                                                                        walk_pose[arms]) / 3
    # moving toward either line, the pose approaches that line's pose continuously
    steps = np.linspace(1.0, 0.0, 21)
    to_walk = np.stack([point(kset, d_z=walk_d, theta_z=np.radians(fall_deg) * s) for s in steps])
    to_fall = np.stack([point(kset, d_z=0.25 - (0.25 - walk_d) * s, theta_z=np.radians(fall_deg))
                        for s in steps])
    for path, target in ((to_walk, walk_pose), (to_fall, fall_pose)):
        poses = space.pose(path, 0)
        dist = np.degrees(rot.angle_between(poses, target[None])).mean(axis=1)  # over joints
        assert dist[0] > 3 and dist[-1] < 1e-6
        assert np.all(np.diff(dist) < 0)  # closer at every step
        assert max_angle_deg(poses[1:], poses[:-1]) < 10


def test_b_values_are_separate_subspaces(kset, space):
    lying = point(kset, theta_z=np.radians(90))
    fall = space.pose(lying[None], kset.behavior("walk_and_fall"))
    stand = space.pose(lying[None], kset.behavior("stand_up"))
    want = kset.animation("stand_up_front").keys[0].quats
    assert np.abs(np.sum(stand[0] * want, axis=-1)).min() > 0.9999
    assert max_angle_deg(fall, stand) > 1
    # standing up has no walking: its subspace ignores D (§6.1 Figure 8b)
    moved = point(kset, theta_z=np.radians(60), d_z=0.4, d_x=0.7)
    still = point(kset, theta_z=np.radians(60))
    assert max_angle_deg(space.pose(moved[None], 1), space.pose(still[None], 1)) < 1e-9


def test_linear_interpolation_takes_the_shortest_arc(tmp_path):
    body = ('[[animation]]\nname = "turn"\nalong = "d_z"\ninterpolation = "linear"\n'
            '[[animation.key]]\nat = 0\n[animation.key.pose]\nchest = [170, 0, 0]\n'
            '[[animation.key]]\nat = 0.5\n[animation.key.pose]\nchest = [-170, 0, 0]\n')
    kset = load_keyframe_set(write_set(tmp_path, body))
    space = PoseSpace(kset)
    chest = kset.skeleton.index("chest")
    quarter = space.pose(point(kset, d_z=0.25)[None], 0)[0, chest]
    # 170 -> -170 degrees is 20 degrees through 180, not 340 back through 0
    half_turn = rot.from_axis_angle(np.array([1.0, 0.0, 0.0]), np.pi)
    assert np.degrees(rot.angle_between(quarter, half_turn)) < 1e-6
    on_the_way = space.pose(point(kset, d_z=0.1)[None], 0)[0, chest]  # 170 + 20 * 0.2
    assert np.degrees(rot.angle_between(on_the_way, half_turn)) == pytest.approx(6.0, abs=1e-6)


def test_single_keyframes_and_added_dimensions_are_exact_and_continuous(tmp_path):
    header = HEADER + '[dimension.emotion]\nrange = [0, 1]\n'
    body = WALK + (
        '[[animation]]\nname = "joy"\nalong = "emotion"\n[[animation.key]]\nat = 1\n'
        '[animation.key.pose]\nshoulder_l = [0, 0, 150]\nshoulder_r = [0, 0, -150]\n'
        '[[keyframe]]\nname = "shrug"\nat = { theta_z = 20, d_z = 0.3 }\n'
        '[keyframe.pose]\nneck = [-20, 0, 0]\nshoulder_l = [0, 0, 20]\n')
    kset = load_keyframe_set(write_set(tmp_path, body, header))
    space = PoseSpace(kset)
    keys = kset.keyframes
    got = space.pose(np.stack([k.coords for k in keys]), 0)
    assert np.abs(np.sum(got * np.stack([k.quats for k in keys]), axis=-1)).min() > 0.9999
    # emotion combines with walking: the arms rise while the legs keep the walk's phase
    skel = kset.skeleton
    happy_walk = space.pose(point(kset, d_z=0.5, emotion=1.0)[None], 0)[0]
    walk = kset.animation("walk").keys[1].quats
    hip = skel.index("hip_r")
    assert max_angle_deg(happy_walk[hip], walk[hip]) < 1e-6
    assert max_angle_deg(happy_walk[skel.index("shoulder_l")], walk[skel.index("shoulder_l")]
                         ) == pytest.approx(150, abs=1e-6)
    s = np.linspace(0, 1, 2001)
    q = np.repeat(point(kset, theta_z=np.radians(20))[None], len(s), axis=0)
    q[:, kset.dim("d_z")] = s
    poses = space.pose(q, 0)
    assert max_angle_deg(poses[1:], poses[:-1]) < 1.0
