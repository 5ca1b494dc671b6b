"""The skeleton's rest pose in S_r and its vectorised forward kinematics."""

from __future__ import annotations

import numpy as np
import pytest

from common import rotations as rot
from common.errors import ConfigError
from sim.skeleton import forward_kinematics, load_skeleton, rest_quats


@pytest.fixture(scope="module")
def skel():
    return load_skeleton()


def test_rest_pose_stands_on_its_soles_in_s_r(skel):
    p = skel.rest_positions()
    lowest = (p[:, 1] - skel.radius).min()
    highest = (p[:, 1] + skel.radius).max()
    assert lowest == pytest.approx(-skel.com_height, abs=0.01)
    assert highest - lowest == pytest.approx(skel.height, abs=0.02)
    for name in ("pelvis", "spine", "chest", "neck", "head", "shoulder_l", "elbow_r",
                 "wrist_l", "hip_r", "knee_l", "ankle_r"):
        skel.index(name)
    # left is +x, the head is up, the toes point forward (+z)
    assert p[skel.index("hand_l"), 0] > 0.1 > -0.1 > p[skel.index("hand_r"), 0]
    assert p[skel.index("head"), 1] > p[skel.index("chest"), 1] > p[skel.index("knee_l"), 1]
    assert p[skel.index("toe_l"), 2] > p[skel.index("ankle_l"), 2] + 0.08


def test_bending_the_left_elbow_moves_only_the_forearm(skel):
    q = rest_quats(skel, 2)
    q[1, skel.index("elbow_l")] = rot.from_euler_xyz(np.array([-90.0, 0.0, 0.0]))
    t = forward_kinematics(skel, q)
    rest, bent = t[0, :, :3, 3], t[1, :, :3, 3]
    moved = np.linalg.norm(bent - rest, axis=1) > 1e-9
    assert [skel.names[j] for j in np.flatnonzero(moved)] == ["wrist_l", "hand_l"]
    # a -90 degree flexion about the left axis swings the hanging forearm forward (+z)
    e, w = bent[skel.index("elbow_l")], bent[skel.index("wrist_l")]
    assert w[2] - e[2] == pytest.approx(np.linalg.norm(skel.offsets[skel.index("wrist_l")]),
                                        abs=0.02)
    assert w[1] == pytest.approx(e[1], abs=0.02)


def test_fk_is_per_character_and_matches_a_hand_chain(skel):
    rng = np.random.default_rng(1)
    q = rot.normalize(rng.normal(size=(5, skel.n_joints, 4)))
    t = forward_kinematics(skel, q)
    assert t.shape == (5, skel.n_joints, 4, 4)
    np.testing.assert_allclose(t[2], forward_kinematics(skel, q[2:3])[0])
    # the hand of character 3, composed joint by joint along its chain
    chain = []
    j = skel.index("hand_r")
    while j >= 0:
        chain.append(j)
        j = skel.parents[j]
    m = np.eye(4)
    for j in reversed(chain):
        local = np.eye(4)
        local[:3, :3] = rot.to_matrix(q[3, j])
        local[:3, 3] = skel.offsets[j]
        m = m @ local
    np.testing.assert_allclose(t[3, skel.index("hand_r")], m, atol=1e-12)
    # rotations stay orthonormal
    r = t[..., :3, :3]
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape),
                               atol=1e-9)


def test_a_malformed_skeleton_names_the_file_and_key(tmp_path):
    bad = tmp_path / "skel.toml"
    bad.write_text('com_height = 0.8\n[[joint]]\nname = "pelvis"\nat = [0, 0.8, 0]\n'
                   'radius = 0.1\n[[joint]]\nname = "knee"\nparent = "hip"\nat = [0, 0.4, 0]\n'
                   'radius = 0.05\n')
    with pytest.raises(ConfigError, match=r"skel.toml: \[joint\[1\]\] parent = 'hip'"):
        load_skeleton(bad)
