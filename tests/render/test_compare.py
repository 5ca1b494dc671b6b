"""``interact render --compare``: two keyframe sets posing the same rigid-body motion, side
by side."""

from __future__ import annotations

import numpy as np
import pytest

from common.configfile import CONFIG_DIR
from interact.cli import main
from interact.trajectories import load_trajectory
from render.camera import Camera
from render.offscreen import probe_video
from render.snapshot import KeyframePoser, SplitPoser
from render.trajectory import COMPARE_GAP, posed, side_by_side


@pytest.fixture(scope="module")
def push_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("cmp") / "push.csv"
    assert main(["simulate", "--duration", "1.5", "--impact",
                 "at=0.2,force=strong,h=1.0,pos=0,dir=0", "--out", str(path)]) == 0
    return path


@pytest.fixture(scope="module")
def stiff_set(tmp_path_factory):
    """The paper set with its forward-fall arms held in: another style on one skeleton."""
    text = (CONFIG_DIR / "keyframes" / "paper.toml").read_text()
    text = text.replace('skeleton = "skeleton.toml"', f'skeleton = "{CONFIG_DIR}/skeleton.toml"')
    path = tmp_path_factory.mktemp("sets") / "stiff.toml"
    path.write_text(text.replace("shoulder_l = [-14, 0, 4]", "shoulder_l = [-60, 0, 30]"))
    return path


def test_both_sets_pose_copies_of_one_motion_side_by_side(push_csv, stiff_set):
    traj = load_trajectory(push_csv)
    cam = Camera()
    both = side_by_side(traj, 2, cam, notes=["left: a", "right: b"])
    assert both.r.shape[1] == 2 and both.snapshot(0.5).status == ["left: a", "right: b"]
    apart = both.r[:, 1] - both.r[:, 0]  # the same motion, a fixed gap across the view
    np.testing.assert_allclose(apart, np.broadcast_to(apart[0], apart.shape))
    assert np.linalg.norm(apart[0]) == pytest.approx(COMPARE_GAP)
    view = cam.view()
    assert abs(apart[0] @ view[0, :3]) == pytest.approx(COMPARE_GAP)  # across the screen
    np.testing.assert_array_equal(both.quat[:, 0], both.quat[:, 1])
    times = traj.frame_times(20.0)
    split = [s.pose.local for s in posed(both, times, SplitPoser(
        [KeyframePoser(), KeyframePoser(str(stiff_set))]))]
    alone = {name: [s.pose.local[0] for s in posed(traj, times, KeyframePoser(path))]
             for name, path in (("a", None), ("b", str(stiff_set)))}
    np.testing.assert_allclose([q[0] for q in split], alone["a"], atol=1e-9)
    np.testing.assert_allclose([q[1] for q in split], alone["b"], atol=1e-9)
    assert not np.allclose(alone["a"], alone["b"])  # the styles differ on the same motion


def test_render_compare_writes_the_video_and_refuses_a_foreign_skeleton(tmp_path, push_csv,
                                                                        stiff_set, capsys):
    out = tmp_path / "cmp.mp4"
    assert main(["render", str(push_csv), "--keyframes", "paper", "--compare", str(stiff_set),
                 "--out", str(out), "--fps", "10", "--size", "320x180", "--samples", "0"]) == 0
    assert "two sets" in capsys.readouterr().out
    assert probe_video(out)["frames"] == 16
    skel = tmp_path / "skel.toml"
    skel.write_text((CONFIG_DIR / "skeleton.toml").read_text().replace("com_height = 0.8 ",
                                                                        "com_height = 0.82 "))
    other = tmp_path / "other.toml"
    other.write_text(stiff_set.read_text().replace(f"{CONFIG_DIR}/skeleton.toml", str(skel)))
    assert main(["render", str(push_csv), "--compare", str(other), "--out", str(out)]) == 2
    assert "must share one skeleton" in capsys.readouterr().err
