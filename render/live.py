"""Rendering a live session without a window: ``interact run --headless --video FILE.mp4``.

The session hands :meth:`LiveVideo.write` a snapshot each time a video frame is due (every
``1 / fps`` seconds of session time); the frame is drawn headless and encoded at once, so the
file grows as the session runs and nothing is held in memory. When drawing falls behind a
wall-clock session, the frame is repeated for the slots it covers, so the video keeps the
session's timing (choppier, never faster). Multisampling is off by default: on a software
renderer it would double the cost of a frame, and the loop's process needs a core.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from render.camera import Camera
from render.offscreen import Offscreen, VideoWriter
from render.overlay import PhysicsOverlay
from render.snapshot import PoseSource, SceneBuilder, Snapshot


class LiveVideo:
    """Snapshots in, MP4 frames out. ``due(t)`` says whether session time ``t`` has reached
    the next frame; ``write`` draws and encodes one (the camera follows the characters)."""

    def __init__(self, path: str | Path, size: tuple[int, int] = (1280, 720),
                 fps: float = 60.0, camera: Camera | None = None,
                 pose_fn: PoseSource | None = None,
                 samples: int = 0, overlay: PhysicsOverlay | None = None) -> None:
        self.fps = fps
        self.camera = camera or Camera()
        self.builder = SceneBuilder(pose_fn=pose_fn, overlay=overlay)
        self.writer = VideoWriter(path, size, fps)
        self.off = Offscreen(size, samples=samples)
        self._next_t: float | None = None

    @property
    def frames(self) -> int:
        return self.writer.frames

    def due(self, t: float) -> bool:
        return self._next_t is None or t >= self._next_t - 1e-9

    def write(self, snap: Snapshot) -> None:
        """Draw ``snap`` into the frame slot(s) up to its time."""
        if self.camera.follow and snap.n:
            c = np.asarray(snap.r, float).mean(axis=0)
            self.camera.target = np.array([c[0], 0.75, c[2]])
        image = self.off.render(self.builder.build(snap), self.camera)
        period = 1.0 / self.fps
        slots = 1 if self._next_t is None else int((snap.t - self._next_t) / period + 1e-9) + 1
        for _ in range(max(slots, 1)):
            self.writer.write(image)
        self._next_t = (snap.t if self._next_t is None else self._next_t) + max(slots, 1) * period

    def close(self) -> None:
        self.writer.close()
        self.off.release()

    def __enter__(self) -> LiveVideo:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
