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


def trajectory(recs: Sequence[TrialRecord]):
    """The trials side by side as one :class:`render.trajectory.Trajectory` (each held at
    its last frame once it is over), with their pushes: the display layers flinch at them,
    and pose every trial in one vectorised pass. (The sheet draws no arrow: a viewer of the
    experiment does not see the push either.)"""
    from render.trajectory import Trajectory

    longest = max(len(r.hidden.t) for r in recs)

    def held(name: str, after=None) -> np.ndarray:
        cols = []
        for rec in recs:
            x = getattr(rec.hidden, name)
            tail = np.repeat(x[-1:] if after is None else np.full_like(x[-1:], after),
                             longest - len(x), axis=0)
            cols.append(np.concatenate([x, tail]))
        return np.stack(cols, axis=1)

    t = next(r.hidden.t for r in recs if len(r.hidden.t) == longest)
    states = np.asarray(STATE_NAMES, dtype=object)[held("state")]
    behaviors = np.asarray(BEHAVIOR_NAMES, dtype=object)[held("behavior")]
    return Trajectory(t, np.arange(len(recs)), held("r"), held("quat"), held("rdot"),
                      held("theta"), held("force", 0.0), held("point", 0.0), states, behaviors,
                      source="the patterns' representatives")


def contact_sheet(groups: Sequence[tuple[str, int, TrialRecord]], out: str | Path) -> Path:
    """``groups``: (pattern label, trial count, representative) per pattern, in order."""
    from PIL import Image, ImageDraw, ImageFont

    from render.camera import Camera
    from render.offscreen import Offscreen
    from render.snapshot import KeyframePoser, SceneBuilder, Snapshot
    from render.trajectory import aim_camera, posed

    rows = math.ceil(len(groups) / PER_ROW)
    cell_w, cell_h = FRAMES * TILE[0], TILE[1] + HEADER
    sheet = Image.new("RGB", (PER_ROW * cell_w, max(rows, 1) * cell_h), BACKGROUND)
    draw = ImageDraw.Draw(sheet)
    font = ImageFont.load_default()
    if not groups:
        sheet.save(out)
        return Path(out)
    recs = [rec for _, _, rec in groups]
    times = [key_frame_times(rec) for rec in recs]
    everyone = trajectory(recs)
    poser = KeyframePoser(recs[0].seen.keyframes)
    builder = SceneBuilder(skeleton=poser.skeleton)
    when = np.unique(np.concatenate(times))
    cameras = []
    for k, rec in enumerate(recs):  # from the character's front-left, whichever way it faced
        camera = Camera(azimuth=-rec.spec.heading + math.radians(70.0),
                        elevation=math.radians(15.0))
        cameras.append((camera, aim_camera(camera, trajectory([rec]), times[k])))
    for k, (label, count, rec) in enumerate(groups):
        x0, y0 = (k % PER_ROW) * cell_w, (k // PER_ROW) * cell_h
        draw.text((x0 + 6, y0 + 3), _fit(f"#{k + 1} ({count} trials): {label}", draw,
                                        font, cell_w - 12), fill=TEXT, font=font)
        draw.text((x0 + 6, y0 + 18), f"shown: {rec.spec.condition.label}, seed {rec.spec.seed}",
                  fill=(170, 200, 255), font=font)
    with Offscreen(TILE, samples=4) as off:
        for snap in posed(everyone, when, poser):
            for k, rec in enumerate(recs):
                for j in np.flatnonzero(np.isclose(times[k], snap.t)):
                    camera, targets = cameras[k]
                    camera.target = targets[j]
                    one = Snapshot(t=snap.t, r=snap.r[k:k + 1], quat=snap.quat[k:k + 1],
                                   pose=snap.pose.take([k]))  # the push is not shown
                    tile = Image.fromarray(off.render(builder.build(one, hud=[]), camera))
                    ImageDraw.Draw(tile).text((4, TILE[1] - 14),
                                              f"{snap.t - rec.spec.push_time:+.1f} s",
                                              fill=TEXT, font=font)
                    x0, y0 = (k % PER_ROW) * cell_w, (k // PER_ROW) * cell_h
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
