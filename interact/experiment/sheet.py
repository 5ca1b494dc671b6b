"""The contact sheet of motion patterns: one representative trial per pattern, a few frames
each (the push, just after, the largest lean, the end), labelled with the pattern and the
trial's condition. Drawn by the project's renderer with its keyframe poser (the trial's set),
from the trial's recorded rigid-body states and push, through ``render.trajectory.posed`` as
every other still and export: a still is what a viewer of the trial saw."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from interact.experiment.trials import TrialRecord
from sim.state import BEHAVIOR_NAMES, STATE_NAMES

TILE = (240, 200)
FRAMES = 4
PER_ROW = 2  # patterns side by side
HEADER = 34  # px of text above each pattern's frames
BACKGROUND = (20, 22, 26)
TEXT = (235, 235, 235)


def key_frame_times(rec: TrialRecord) -> np.ndarray:
    """The push, half a second on, the largest lean (or 1.2 s on), and the end."""
    h = rec.hidden
    push = rec.spec.push_time
    after = h.t >= push
    tilt = np.where(after, np.hypot(h.theta[:, 0], h.theta[:, 2]), -1.0)
    peak = float(h.t[int(np.argmax(tilt))])
    if peak < push + 0.8:
        peak = push + 1.2
    times = np.array([push, push + 0.5, peak, float(h.t[-1])])
    return np.clip(np.sort(times), h.t[0], h.t[-1])


def trajectory(rec: TrialRecord):
    """The trial as a one-character :class:`render.trajectory.Trajectory`, with its push
    (the display layers flinch at it; the sheet draws no arrow: a viewer of the experiment
    does not see the push either)."""
    from render.trajectory import Trajectory

    h = rec.hidden
    states = np.array([[STATE_NAMES[s]] for s in h.state], dtype=object)
    behaviors = np.array([[BEHAVIOR_NAMES[b]] for b in h.behavior], dtype=object)
    return Trajectory(h.t, np.arange(1), h.r[:, None], h.quat[:, None], h.rdot[:, None],
                      h.theta[:, None], h.force[:, None], h.point[:, None], states, behaviors,
                      source=f"seed {rec.spec.seed} {rec.spec.condition.label}")


def contact_sheet(groups: Sequence[tuple[str, int, TrialRecord]], out: str | Path) -> Path:
    """``groups``: (pattern label, trial count, representative) per pattern, in order."""
    from PIL import Image, ImageDraw, ImageFont

    from render.camera import Camera
    from render.offscreen import Offscreen
    from render.snapshot import KeyframePoser, SceneBuilder
    from render.trajectory import aim_camera, posed

    rows = math.ceil(len(groups) / PER_ROW)
    cell_w, cell_h = FRAMES * TILE[0], TILE[1] + HEADER
    sheet = Image.new("RGB", (PER_ROW * cell_w, max(rows, 1) * cell_h), BACKGROUND)
    draw = ImageDraw.Draw(sheet)
    font = ImageFont.load_default()
    with Offscreen(TILE, samples=4) as off:
        for k, (label, count, rec) in enumerate(groups):
            x0, y0 = (k % PER_ROW) * cell_w, (k // PER_ROW) * cell_h
            spec = rec.spec
            draw.text((x0 + 6, y0 + 3), _fit(f"#{k + 1} ({count} trials): {label}", draw,
                                            font, cell_w - 12), fill=TEXT, font=font)
            draw.text((x0 + 6, y0 + 18), f"shown: {spec.condition.label}, seed {spec.seed}",
                      fill=(170, 200, 255), font=font)
            traj = trajectory(rec)
            times = key_frame_times(rec)
            # from the character's front-left, whichever way it faced
            camera = Camera(azimuth=-spec.heading + math.radians(70.0),
                            elevation=math.radians(15.0))
            targets = aim_camera(camera, traj, times)
            poser = KeyframePoser(rec.seen.keyframes)
            builder = SceneBuilder(skeleton=poser.skeleton)
            for j, (snap, target) in enumerate(zip(posed(traj, times, poser), targets,
                                                   strict=True)):
                camera.target = target
                snap.force = snap.point = snap.arrows = None  # the push is not shown
                image = off.render(builder.build(snap, hud=[]), camera)
                tile = Image.fromarray(image)
                ImageDraw.Draw(tile).text((4, TILE[1] - 14),
                                          f"{snap.t - spec.push_time:+.1f} s", fill=TEXT,
                                          font=font)
                sheet.paste(tile, (x0 + j * TILE[0], y0 + HEADER))
    out = Path(out)
    sheet.save(out)
    return out


def _fit(text: str, draw, font, width: int) -> str:
    """``text`` cut with an ellipsis to fit ``width`` pixels."""
    if draw.textlength(text, font=font) <= width:
        return text
    while text and draw.textlength(text + "…", font=font) > width:
        text = text[:-1]
    return text + "…"
