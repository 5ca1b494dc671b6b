"""``interact keyframes list``, ``interact pose`` and ``interact bench pose``."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from common import rotations as rot
from interact.cli import main
from sim.interpolation import PoseSpace
from sim.keyframes import load_keyframe_set


def run(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_keyframes_list_json_gives_coordinates_and_poses(capsys):
    code, out, _ = run(["keyframes", "list", "--json"], capsys)
    assert code == 0
    items = json.loads(out)
    kset = load_keyframe_set()
    assert len(items) == 57
    assert set(items[0]) == {"animation", "theta_x", "theta_z", "d_x", "d_z", "b", "pose"}
    assert set(items[0]["pose"]) == set(kset.skeleton.names)
    lying = next(i for i in items if i["animation"] == "fall_forward" and i["theta_z"] > 1.5)
    assert lying["theta_z"] == pytest.approx(np.pi / 2) and lying["d_z"] == 0.25
    assert lying["b"] == "walk_and_fall"
    want = kset.animation("fall_forward").keys[-1].quats
    got = np.array([lying["pose"][n] for n in kset.skeleton.names])
    np.testing.assert_allclose(got, want, atol=1e-8)
    code, out, _ = run(["keyframes", "list"], capsys)
    assert code == 0 and "12 animations, 57 keyframes" in out
    assert "stand_up_back" in out and "theta_z=-90°" in out


def test_pose_at_a_point_is_the_interpolated_pose(capsys):
    kset = load_keyframe_set()
    space = PoseSpace(kset)
    code, out, _ = run(["pose", "--at", "theta_x=0,theta_z=35,d_x=0,d_z=0.25,"  # degrees
                        "b=walk_and_fall"], capsys)
    assert code == 0
    pose = json.loads(out)
    got = np.array([pose[n] for n in kset.skeleton.names])
    want = kset.animation("fall_forward").keys[1].quats  # 35 degrees, at the keyframe
    assert np.abs(np.sum(got * want, axis=-1)).min() > 0.9999
    code, out, _ = run(["pose", "--at", "theta_z=-70,d_z=0.4,b=stand_up"], capsys)
    q = kset.hub.copy()
    q[kset.dim("theta_z")], q[kset.dim("d_z")] = np.radians(-70), 0.4
    want = space.pose(q[None], kset.behavior("stand_up"))[0]
    got = np.array([json.loads(out)[n] for n in kset.skeleton.names])
    np.testing.assert_allclose(got, want, atol=1e-8)


@pytest.mark.parametrize(("args", "message"), [
    (["--at", "theta_y=0.1"], "--at: unknown coordinate 'theta_y'"),
    (["--at", "theta_z=100"], "--at: theta_z=100 is outside [-90, 90]°"),
    (["--at", "b=dance"], "--at: b=dance: unknown behaviour"),
    (["--at", "d_z=half"], "--at: d_z='half' is not a number"),
    (["--trajectory", "nope.csv"], "--trajectory needs --out"),
])
def test_pose_refuses_bad_input_in_one_line(capsys, args, message):
    code, _, err = run(["pose", *args], capsys)
    assert code == 2 and err.count("\n") == 1 and message in err


def test_pose_along_a_simulated_trajectory(tmp_path, capsys):
    traj, out = tmp_path / "traj.csv", tmp_path / "poses.csv"
    assert main(["simulate", "--characters", "2", "--duration", "1.5", "--impact",
                 "at=0.2,force=strong,h=1.0,pos=180,id=1", "--out", str(traj)]) == 0
    capsys.readouterr()
    code, text, _ = run(["pose", "--trajectory", str(traj), "--out", str(out)], capsys)
    assert code == 0 and "2 character(s)" in text
    kset = load_keyframe_set()
    rows = list(csv.reader(out.open()))
    header = rows[0]
    assert header[:2] == ["t", "id"]
    assert header[2:6] == ["pelvis.w", "pelvis.x", "pelvis.y", "pelvis.z"]
    assert len(header) == 2 + 4 * kset.skeleton.n_joints
    src = list(csv.reader(traj.open()))
    assert len(rows) == len(src)
    assert [r[:2] for r in rows[1:]] == [[f"{float(r[0]):.4f}", r[1]] for r in src[1:]]
    body = np.array([[float(v) for v in r] for r in rows[1:]])
    quats = body[:, 2:].reshape(len(body), -1, 4)
    np.testing.assert_allclose(np.linalg.norm(quats, axis=-1), 1.0, atol=1e-5)
    still, pushed = quats[body[:, 1] == 0], quats[body[:, 1] == 1]
    assert np.degrees(rot.angle_between(still[-1], still[0])).max() < 1.0
    assert np.degrees(rot.angle_between(pushed[1:], pushed[:-1])).max(axis=1).max() > 1.0
    bad = tmp_path / "bad.csv"
    bad.write_text(traj.read_text().splitlines()[0] + "\n" + "\n".join(
        traj.read_text().splitlines()[1:4]) + "\n")
    code, _, err = run(["pose", "--trajectory", str(bad), "--out", str(out)], capsys)
    assert code == 2 and "every character needs one row at every sample time" in err


def test_bench_pose_json(capsys):
    code, out, _ = run(["bench", "pose", "--json", "--seconds", "0.02"], capsys)
    assert code == 0
    results = json.loads(out)["results"]
    assert [r["characters"] for r in results] == [1, 100, 1000]
    assert all(r["poses_per_s"] > 0 for r in results)
    assert results[2]["poses_per_s"] > results[0]["poses_per_s"]  # vectorised
