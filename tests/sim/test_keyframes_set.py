"""Keyframe set files: the default set's shape, mirroring, and one-line refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common import rotations as rot
from common.errors import ConfigError
from interact.cli import main
from sim.keyframes import load_keyframe_set

HEADER = """
behaviors = ["walk_and_fall", "stand_up"]
[dimension.theta_x]
range = [-180, 180]
unit = "deg"
periodic = true
lateral = true
[dimension.theta_z]
range = [-90, 90]
unit = "deg"
[dimension.d_x]
range = [0, 1]
periodic = true
lateral = true
[dimension.d_z]
range = [0, 1]
periodic = true
"""

WALK = """
[[animation]]
name = "walk"
along = "d_z"
[[animation.key]]
at = 0
[animation.key.pose]
hip_l = [-20, 0, 0]
[[animation.key]]
at = 0.5
[animation.key.pose]
hip_r = [-20, 0, 0]
"""


def write_set(tmp_path, body: str, header: str = HEADER):
    p = tmp_path / "set.toml"
    p.write_text(header + body)
    return p


def test_default_set_has_the_papers_shape():
    kset = load_keyframe_set()
    assert [d.name for d in kset.dims] == ["theta_x", "theta_z", "d_x", "d_z"]
    assert kset.behaviors == ["walk_and_fall", "stand_up"]
    assert len(kset.animations) == 12 and len(kset.keyframes) == 57
    ix, iz, idx, idz = (kset.dim(n) for n in ("theta_x", "theta_z", "d_x", "d_z"))
    for a in kset.animations:
        along = kset.dims[a.along].name
        if kset.behaviors[a.b] == "walk_and_fall":
            # §6.1: every keyframe in the (theta_x = 0, d_x = 0) or (theta_z = 0, d_z = 0) plane
            for k in a.keys:
                assert (k.coords[ix] == 0 and k.coords[idx] == 0) or (
                    k.coords[iz] == 0 and k.coords[idz] == 0), (a.name, k.index)
        else:  # standing up: on the (theta_x = 0, d_x = 0, d_z = 0) line, along theta_z
            assert along == "theta_z"
            assert all(k.coords[ix] == k.coords[idx] == k.coords[idz] == 0 for k in a.keys)
    assert {kset.dims[a.along].name for a in kset.animations} == {"theta_x", "theta_z", "d_x",
                                                                  "d_z"}
    for k in kset.keyframes:
        np.testing.assert_allclose(np.linalg.norm(k.quats, axis=1), 1.0)


def test_a_mirrored_animation_is_the_mirror_image():
    kset = load_keyframe_set()
    left, right = kset.animation("fall_left"), kset.animation("fall_right")
    skel = kset.skeleton
    ix = kset.dim("theta_x")
    for a, b in zip(left.keys, right.keys, strict=True):
        assert b.coords[ix] == pytest.approx(-a.coords[ix])
        # the right elbow of the mirror is the left elbow reflected in the x = 0 plane
        ea = rot.to_euler_xyz(a.quats[skel.index("shoulder_l")])
        eb = rot.to_euler_xyz(b.quats[skel.index("shoulder_r")])
        np.testing.assert_allclose(eb, ea * [1, -1, -1], atol=1e-9)
    stride = kset.animation("fall_forward_left_foot")
    assert stride.anchor[kset.dim("d_z")] == 0.75


@pytest.mark.parametrize(("body", "message"), [
    (WALK.replace("hip_l", "hip_left"),
     "animation 'walk' keyframe 0 (d_z = 0): unknown joint 'hip_left'"),
    (WALK.replace("at = 0.5", "at = 1.5"),
     "animation 'walk' keyframe 1: d_z = 1.5 is outside the declared range [0, 1]"),
    (WALK.replace("at = 0.5", "at = 0"),
     "animation 'walk' keyframe 1 (theta_x = 0, theta_z = 0, d_x = 0, d_z = 0): same point as "
     "animation 'walk' keyframe 0"),
    (WALK.replace('along = "d_z"', 'along = "d_z"\nb = "dancing"'),
     "animation 'walk': b = 'dancing': unknown behaviour (declared: walk_and_fall, stand_up)"),
    (WALK.replace('along = "d_z"', 'along = "speed"'), "animation 'walk': along = speed: "
     "unknown dimension"),
    (WALK.replace("hip_l = [-20, 0, 0]", "hip_l = [-20, 0]"),
     "animation 'walk' keyframe 0 (d_z = 0): hip_l = [-20, 0]: must be [x, y, z]"),
    (WALK + '[[animation]]\nname = "fall"\nalong = "theta_z"\n[[animation.key]]\nat = 95\n'
     '[animation.key.pose]\nspine = [30, 0, 0]\n',
     "animation 'fall' keyframe 0: theta_z = 95 is outside the declared range [-90, 90]"),
    (WALK + '[[animation]]\nname = "side"\nalong = "d_x"\n[[animation.key]]\nat = 0\n'
     '[animation.key.pose]\nspine = [30, 0, 0]\n',
     "animation 'side' keyframe 0 (theta_x = 0, theta_z = 0, d_x = 0, d_z = 0): same point as "
     "animation 'walk' keyframe 0 (theta_x = 0, theta_z = 0, d_x = 0, d_z = 0) with a different "
     "pose"),
    (WALK + '[[animation]]\nname = "back"\nmirror = "fall"\n',
     "animation 'back': mirror = 'fall': no earlier animation of that name"),
])
def test_malformed_sets_are_refused_in_one_line(tmp_path, capsys, body, message):
    path = write_set(tmp_path, body)
    with pytest.raises(ConfigError) as err:
        load_keyframe_set(path)
    text = str(err.value)
    assert text.startswith(f"{path}: ") and message in text and "\n" not in text
    assert main(["keyframes", "list", "--set", str(path)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and message in lines[0]


def test_equal_keyframes_at_one_point_are_accepted(tmp_path):
    # the sidestep and the walk both start at the neutral stance: the same pose is fine
    body = WALK + ('[[animation]]\nname = "side"\nalong = "d_x"\n[[animation.key]]\nat = 0\n'
                   '[animation.key.pose]\nhip_l = [-20, 0, 0]\n')
    assert len(load_keyframe_set(write_set(tmp_path, body)).keyframes) == 3


def test_a_set_declares_its_own_dimensions(tmp_path):
    header = HEADER + '[dimension.emotion]\nrange = [0, 1]\ndefault = 0\n'
    body = WALK + ('[[animation]]\nname = "joy"\nalong = "emotion"\n[[animation.key]]\nat = 1\n'
                   '[animation.key.pose]\nshoulder_l = [0, 0, 150]\n')
    kset = load_keyframe_set(write_set(tmp_path, body, header))
    assert [d.name for d in kset.dims][-1] == "emotion"
    k = kset.animation("joy").keys[0]
    assert k.coords[kset.dim("emotion")] == 1.0
    assert math.degrees(rot.angle_between(k.quats[kset.skeleton.index("shoulder_l")],
                                          np.array([1.0, 0, 0, 0]))) == pytest.approx(150)
