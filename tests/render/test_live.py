"""The live session's side: a video of snapshots as they come."""

from __future__ import annotations

import numpy as np

from render.live import LiveVideo
from render.offscreen import probe_video
from render.snapshot import Snapshot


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



def test_live_video_keeps_session_time_when_drawing_falls_behind(tmp_path):
    with LiveVideo(tmp_path / "slow.mp4", size=(64, 48), fps=20.0) as video:
        for t in (0.0, 0.26, 0.31, 1.0):  # snapshots arrive late and unevenly
            assert video.due(t)
            video.write(Snapshot(t=t, r=np.array([[0.0, 0.8, 0.0]]),
                                 quat=np.array([[1.0, 0, 0, 0]])))
        frames = video.frames
    assert frames == 21  # one per 50 ms slot from 0 to 1.0 s: the video lasts as long
