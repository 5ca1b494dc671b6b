"""A session recording read back as a trajectory and rendered (interact/trajectories.py)."""

from __future__ import annotations

import math

import numpy as np

from interact.cli import main
from interact.trajectories import load_trajectory


def test_render_a_session_recording(tmp_path, capsys):
    rec = tmp_path / "s.mcap"
    assert main(["run", "--sim-clock", "--headless", "--duration", "1.2", "--quiet",
                 "--device", "mock://impacts?t=0.3&magnitude=strong", "--record", str(rec)]) == 0
    traj = load_trajectory(rec)
    acting = np.linalg.norm(traj.force[:, 0], axis=1) > 0
    assert acting.any() and not acting[0] and not acting[-1]
    start = traj.t[acting][0]
    assert 0.28 <= start <= 0.33  # the impact the mock was told to give
    assert traj.r[-1, 0, 2] < traj.r[0, 0, 2] - 0.05  # pushed back (-z) by the chest push
    capsys.readouterr()
    assert main(["render", str(rec), "--out", str(tmp_path / "s.mp4"), "--size", "96x64",
                 "--fps", "10"]) == 0
    n = math.floor(traj.duration * 10 + 1e-9) + 1
    assert f"wrote {n} frames" in capsys.readouterr().out
