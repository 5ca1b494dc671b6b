"""The correspondence function (§5.2, eqs. 6-9), B cross-fades, and smooth poses along the
motions the simulation core generates for weak and strong pushes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from common import rotations as rot
from sim.config import load_sim_config
from sim.correspondence import Animator, Correspondence, behavior_indices
from sim.impacts import Impact
from sim.keyframes import load_keyframe_set
from sim.state import BEHAVIOR_NAMES, STATE_NAMES, heading_frame
from sim.world import World


def test_heading_frame_follows_sim_api():
    exc, ezc = heading_frame(-np.array([0.0, np.pi / 2]))  # psi = -theta_y
    np.testing.assert_allclose(ezc, [[0, 0, 1], [-1, 0, 0]], atol=1e-12)  # theta_y grows clockwise
    np.testing.assert_allclose(exc, np.cross([0, 1, 0], ezc), atol=1e-12)


def test_travelled_distance_along_the_heading_frame(kset):
    """Eqs. 6-9 for a character sidling along a curve while it turns."""
    n, dt, steps = 3, 0.01, 250
    corr = Correspondence(kset, n)
    fwd, side = np.array([1.3, -0.6, 0.0]), np.array([0.4, 0.0, 0.25])  # m/s per character
    for k in range(steps + 1):
        t = k * dt
        theta_y = np.array([0.0, 0.7, 0.3 * t])  # the third one turns as it goes
        exc, ezc = heading_frame(-theta_y)
        speed = np.array([1.0, 1.0, 2.0 * t])  # the third one accelerates: D = t^2 there
        v = (fwd * speed)[:, None] * ezc + (side * speed)[:, None] * exc + [0.0, 0.5, 0.0]
        theta = np.column_stack([[0.1, -0.2, 0.0], theta_y, [0.3, 0.0, -0.4]])
        q = corr.update(dt, v, theta)
    duration = steps * dt
    travelled = np.array([1.0, 1.0, duration]) * duration  # integral of speed
    np.testing.assert_allclose(corr.d_front, fwd * travelled, atol=1e-9)
    np.testing.assert_allclose(corr.d_side, side * travelled, atol=1e-9)
    d_z = (fwd * travelled / kset.stride_front) % 1.0
    d_x = (side * travelled / kset.stride_side) % 1.0
    np.testing.assert_allclose(q[:, kset.dim("d_z")], d_z, atol=1e-9)
    np.testing.assert_allclose(q[:, kset.dim("d_x")], d_x, atol=1e-9)
    # Theta = theta (identity)
    np.testing.assert_allclose(q[:, kset.dim("theta_x")], [0.1, -0.2, 0.0])
    np.testing.assert_allclose(q[:, kset.dim("theta_z")], [0.3, 0.0, -0.4])
    assert ((q[:, kset.dim("d_z")] >= 0) & (q[:, kset.dim("d_z")] < 1)).all()


def test_a_change_of_b_cross_fades_over_the_blend_time(kset, space):
    anim = Animator(space, 2, blend_time=0.4)
    walk, stand = behavior_indices(kset, ["walk_and_fall", "stand_up"])
    theta = np.zeros((2, 3))
    theta[:, 2] = np.radians(45)  # half way down: the two subspaces differ here
    still = np.zeros((2, 3))
    poses = [anim.update(0.01, still, theta, np.array([walk, walk])) for _ in range(5)]
    q = anim.correspondence.coords(theta)
    walking, standing = space.pose(q, walk), space.pose(q, stand)
    for _ in range(60):  # character 1 starts standing up at this sample, for 0.6 s
        poses.append(anim.update(0.01, still, theta, np.array([walk, stand])))
    p = np.stack(poses)
    steps = np.degrees(rot.angle_between(p[1:], p[:-1])).max(axis=2)
    gap = np.degrees(rot.angle_between(walking[1], standing[1])).max()
    assert gap > 20
    assert steps[:, 0].max() < 1e-9  # character 0 never changes
    assert steps[:, 1].max() < gap / 10  # no snap: spread over the fade
    halfway = p[5 + 20, 1]
    assert np.degrees(rot.angle_between(halfway, walking[1])).max() > gap / 4
    assert np.degrees(rot.angle_between(halfway, standing[1])).max() > gap / 4
    assert np.degrees(rot.angle_between(p[5 + 41:, 1], standing[1])).max() < 1e-4  # done
    # a change back in the middle of a fade continues from where the fade is
    anim2 = Animator(space, 1, blend_time=0.4)
    seq = [walk] * 5 + [stand] * 15 + [walk] * 50
    p2 = np.stack([anim2.update(0.01, still[:1], theta[:1], np.array([b])) for b in seq])
    assert np.degrees(rot.angle_between(p2[1:], p2[:-1])).max() < gap / 10
    assert np.degrees(rot.angle_between(p2[-1], walking[0])).max() < 1e-4


@pytest.fixture(scope="module")
def pushed_poses(space):
    """Weak and strong pushes from the front, behind and the side, 8 s at 100 Hz."""
    cfg = load_sim_config()
    cfg = replace(cfg, world=replace(cfg.world, spacing=8.0, character_contacts=False))
    impacts = [(cfg.impacts.weak, 0.0), (cfg.impacts.strong, 0.0), (cfg.impacts.strong, 180.0),
               (cfg.impacts.strong, 90.0), (cfg.impacts.weak, 90.0)]
    world = World(cfg, len(impacts))
    for i, (force, pos) in enumerate(impacts):
        world.schedule_impact(Impact(at=0.3, force=force, duration=0.1, h=1.0, pos_deg=pos,
                                     dir_deg=0.0, id=i))
    anim = Animator(space, len(impacts))
    names = np.array(BEHAVIOR_NAMES)
    poses, qs, behaviors, states = [], [], [], []
    every = int(round(0.01 / world.dt))
    for k in range(int(round(8.0 / world.dt)) + 1):
        if k % every == 0:
            s = world.state()
            b = behavior_indices(space.kset, names[s.behavior])
            poses.append(anim.update(0.01, s.rdot, s.theta, b))
            qs.append(anim.correspondence.coords(s.theta))
            behaviors.append(b)
            states.append(s.state)
        world.step()
    return np.stack(poses), np.stack(qs), np.stack(behaviors), np.stack(states)


def test_poses_along_simulated_pushes_never_jump(kset, pushed_poses):
    poses, q, behavior, state = pushed_poses
    step = np.degrees(rot.angle_between(poses[1:], poses[:-1]))  # (T-1, N, J)
    assert step.max() <= 20.0, np.unravel_index(step.argmax(), step.shape)
    # the runs cover what the limit is about: walking phases wrapping, a fall, and B changing
    dz = q[:, :, kset.dim("d_z")]
    wraps = np.abs(np.diff(dz, axis=0)) > 0.5
    assert wraps.any()
    assert (state == STATE_NAMES.index("fallen")).any()
    changes = np.diff(behavior, axis=0) != 0
    assert changes.any()
    # across those moments too (the largest step within 5 samples of a wrap or a B change)
    near = np.zeros_like(changes)
    for k in range(-5, 6):
        near |= np.roll(wraps | changes, k, axis=0)
    assert step.max(axis=2)[near].max() <= 20.0
    # and the character did move its limbs: the poses are not frozen
    assert step.max() > 5
    np.testing.assert_allclose(np.linalg.norm(poses, axis=-1), 1.0, atol=1e-9)


def test_an_added_dimension_is_driven_by_the_caller(tmp_path):
    from .test_keyframes_set import HEADER, WALK, write_set

    header = HEADER + '[dimension.emotion]\nrange = [0, 1]\ndefault = 0.2\n'
    kset = load_keyframe_set(write_set(tmp_path, WALK, header))
    corr = Correspondence(kset, 2)
    q = corr.update(0.01, np.zeros((2, 3)), np.zeros((2, 3)))
    e = kset.dim("emotion")
    np.testing.assert_allclose(q[:, e], 0.2)  # its default until the AI sets it
    corr.set("emotion", np.array([0.0, 1.5]))
    q = corr.update(0.01, np.zeros((2, 3)), np.zeros((2, 3)))
    np.testing.assert_allclose(q[:, e], [0.0, 1.0])  # clipped to the declared range
