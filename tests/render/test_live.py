"""The live session's side: a video of snapshots as they come, and the loop's snapshot shown."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from render.live import LiveVideo
from render.offscreen import probe_video
from render.snapshot import Snapshot, from_loop, hud_blocks


def test_live_video_takes_a_frame_each_period_of_session_time(tmp_path):
    out = tmp_path / "live.mp4"
    with LiveVideo(out, size=(128, 96), fps=20.0, samples=0) as video:
        for k in range(31):  # 0.3 s of a 100 Hz session
            t = k * 0.01
            if video.due(t):
                video.write(Snapshot(t=t, r=np.array([[0.0, 0.8, -t]]),
                                     quat=np.array([[1.0, 0, 0, 0]])))
        frames = video.frames
    assert frames == 7  # t = 0, 0.05, ..., 0.30
    info = probe_video(out)
    assert info["frames"] == 7 and info["size"] == (128, 96)


def test_loop_snapshot_becomes_names_and_status_lines():
    s = SimpleNamespace(
        sim_time=1.25, r=np.array([[0.0, 0.8, 0.0], [2.0, 0.8, 0.0]]),
        quat=np.tile([1.0, 0, 0, 0], (2, 1)), rdot=np.zeros((2, 3)), theta=np.zeros((2, 3)),
        state=np.array([0, 2]), behavior=np.array([0, 1]),
        force=np.array([[0.0, 0, -300.0], [0, 0, 0]]), point=np.array([[0, 1.0, 0.1], [0] * 3]),
        loop_rate_hz=999.7, lateness_p99_us=42.0, overruns=3,
        connected=np.array([1, 0]), device_rate_hz=np.array([1000.2, 0.0]),
        status={"devices": [{"index": 0, "name": "mock://sine"}]})
    snap = from_loop(s)
    assert snap.state == ["upright", "fallen"] and snap.behavior == ["walk_and_fall", "stand_up"]
    assert snap.acting().tolist() == [True, False]
    text = hud_blocks(snap)[0][1]
    assert "loop   1000 Hz" in text and "late p99   42 us" in text and "overruns 3" in text
    assert "mock://sine: 1000 Hz" in text and "device 1: DISCONNECTED" in text
    assert "#1 fallen  B: stand_up" in text and "force 300 N" in text
