"""``interact pose --trajectory --positions``: the displayed character's points, from the very
code path the renderer draws with, as CSV or JSON, with the floor/float/slide figures."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from interact.cli import main
from interact.trajectories import load_trajectory
from render.snapshot import KeyframePoser
from render.trajectory import posed


@pytest.fixture(scope="module")
def push_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("pos") / "push.csv"
    assert main(["simulate", "--characters", "2", "--duration", "2.0", "--impact",
                 "at=0.3,force=strong,h=1.0,pos=0,dir=0,id=1", "--out", str(path)]) == 0
    return path


def run(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_positions_csv_are_what_the_renderer_draws(tmp_path, push_csv, capsys):
    out = tmp_path / "pos.csv"
    code, text, _ = run(["pose", "--trajectory", str(push_csv), "--positions", "--fps", "30",
                         "--out", str(out)], capsys)
    assert code == 0 and "61 frames of 2 character(s), as displayed" in text
    assert "character 1: below floor 0.0 cm, float" in text
    rows = list(csv.reader(out.open()))
    poser = KeyframePoser()
    names = poser.skeleton.point_names
    assert rows[0] == (["t", "id"] + [f"{n}_{c}" for n in names for c in "xyz"]
                       + ["planted"])
    assert len(rows) == 1 + 61 * 2
    traj = load_trajectory(push_csv)
    poses = [s.pose for s in posed(traj, traj.frame_times(30.0), poser)]
    got = np.array([[float(v) for v in r[2:-1]] for r in rows[1:]]).reshape(61, 2, -1, 3)
    np.testing.assert_allclose(got, np.stack([p.points for p in poses]), atol=1e-5)
    planted = [r[-1] for r in rows[1:]]
    assert planted[0] == "foot_l+foot_r"  # standing still at the start
    assert {p for row in planted for p in row.split("+") if p} <= set(poses[0].limb_names)
    # the bare keyframe pose differs: it hangs from the rigid body
    raw = tmp_path / "raw.csv"
    code, text, _ = run(["pose", "--trajectory", str(push_csv), "--positions", "--fps", "30",
                         "--raw", "--out", str(raw)], capsys)
    assert code == 0 and "without the display layers" in text
    raw_xyz = np.array([[float(v) for v in r[2:-1]] for r in list(csv.reader(raw.open()))[1:]])
    assert np.abs(raw_xyz.reshape(got.shape) - got).max() > 0.05


def test_positions_json_at_every_sample(push_csv, capsys):
    code, text, _ = run(["pose", "--trajectory", str(push_csv), "--positions", "--json"],
                        capsys)
    assert code == 0
    doc = json.loads(text)
    traj = load_trajectory(push_csv)
    assert len(doc["frames"]) == len(traj.t) * 2
    first = doc["frames"][0]
    assert first["t"] == 0.0 and first["id"] == 0 and len(first["xyz"]) == len(doc["points"])
    assert doc["limbs"] == ["foot_l", "foot_r", "hand_l", "hand_r"]
    assert set(doc["figures"]) == {"0", "1"} and doc["figures"]["0"]["penetration"] < 0.01


@pytest.mark.parametrize(("args", "message"), [
    (["--positions", "--json", "--out", "x.csv"], "--positions needs --out FILE.csv"),
    (["--positions"], "--positions needs --out FILE.csv"),
    (["--fps", "30", "--out", "x.csv"], "--fps goes with --positions"),
    (["--positions", "--fps", "0", "--json"], "--fps 0: must be between 0.1 and 1000"),
])
def test_positions_refuses_bad_flags_in_one_line(push_csv, capsys, args, message):
    code, _, err = run(["pose", "--trajectory", str(push_csv), *args], capsys)
    assert code == 2 and err.count("\n") == 1 and message in err
