"""The participant study of paper §6.2: a person watches reactions and names the push.

Trials are drawn at random from Figure 9's grid (with the nuisance model of the protocol)
and simulated before the window opens. The window plays each reaction as a 30 fps clip,
as often as the participant asks (space); the participant chooses θpos, θdir, h and |F|
with keys (the choices are listed as in Figure 9, and the chosen push is drawn as an arrow
where the character stood) and confirms with Enter. Every answer is appended to the
participant's CSV at once, so stopping (Esc) or a crash loses nothing.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import glfw
import numpy as np

from common.errors import UserError
from interact.experiment.design import FORCES, Protocol, draw_trial, figure9_grid
from interact.experiment.report import STUDY_COLUMNS, read_csv_rows
from interact.experiment.trials import TrialRecord, run_batch
from render.camera import Camera
from render.snapshot import KeyframePoser, SceneBuilder, Snapshot
from sim.config import SimConfig
from sim.display import DisplayedPose
from sim.state import BEHAVIOR_NAMES, STATE_NAMES

FPS = 60.0  # window frames per second (the clip itself is the protocol's fps)
KEYS = {
    glfw.KEY_1: "pos:-45", glfw.KEY_2: "pos:0", glfw.KEY_3: "pos:45",
    glfw.KEY_4: "dir:-45", glfw.KEY_5: "dir:0", glfw.KEY_6: "dir:45",
    glfw.KEY_7: "h:0", glfw.KEY_8: "h:0.5", glfw.KEY_9: "h:1",
    glfw.KEY_KP_1: "pos:-45", glfw.KEY_KP_2: "pos:0", glfw.KEY_KP_3: "pos:45",
    glfw.KEY_KP_4: "dir:-45", glfw.KEY_KP_5: "dir:0", glfw.KEY_KP_6: "dir:45",
    glfw.KEY_KP_7: "h:0", glfw.KEY_KP_8: "h:0.5", glfw.KEY_KP_9: "h:1",
    glfw.KEY_W: "force:weak", glfw.KEY_S: "force:strong",
    glfw.KEY_SPACE: "replay", glfw.KEY_ENTER: "confirm", glfw.KEY_KP_ENTER: "confirm",
    glfw.KEY_BACKSPACE: "clear", glfw.KEY_ESCAPE: "quit",
    glfw.KEY_H: "hud", glfw.KEY_C: "camera",
}
HELP = ("space: replay   enter: next trial   backspace: clear   esc: stop (answers so far "
        "are kept)   drag: orbit   scroll: zoom")
CHOICES = (  # (answer key, title, [(key, value, words)]) as Figure 9 lays them out
    ("pos", "where (pos)", [("1", -45.0, "45 right"), ("2", 0.0, "front"),
                            ("3", 45.0, "45 left")]),
    ("dir", "turn (dir)", [("4", -45.0, "45 right"), ("5", 0.0, "straight in"),
                           ("6", 45.0, "45 left")]),
    ("h", "height (h)", [("7", 0.0, "0 m, feet"), ("8", 0.5, "0.5 m"), ("9", 1.0, "1 m")]),
    ("force", "force", [("W", 0.0, "weak"), ("S", 1.0, "strong")]),
)


def study_trials(cfg: SimConfig, proto: Protocol, count: int, seed: int) -> list:
    """``count`` trials of conditions drawn at random (with replacement, as in §6.2), each
    with its own nuisance draw."""
    grid = figure9_grid()
    rng = np.random.default_rng(seed)
    picks = rng.integers(len(grid), size=count)
    return [draw_trial(proto, seed * 1000 + k, int(i), grid[int(i)], cfg.impacts,
                       cfg.character.height) for k, i in enumerate(picks)]


@dataclass
class _Clip:
    record: TrialRecord
    poses: list[DisplayedPose]  # the displayed character of each frame

    @property
    def duration(self) -> float:
        return (len(self.poses) - 1) / self.record.seen.fps


def _clip(rec: TrialRecord) -> _Clip:
    """The trial's frames with their poses, as the renderer's keyframe poser makes them."""
    poser = KeyframePoser(rec.seen.keyframes)
    h = rec.hidden
    poses = [poser(Snapshot(t=float(h.t[i]), r=h.r[i:i + 1], quat=h.quat[i:i + 1],
                            rdot=h.rdot[i:i + 1], theta=h.theta[i:i + 1],
                            state=[STATE_NAMES[h.state[i]]],
                            behavior=[BEHAVIOR_NAMES[h.behavior[i]]],
                            force=h.force[i:i + 1], point=h.point[i:i + 1]))
             for i in range(len(h.t))]
    return _Clip(rec, poses)


@dataclass
class _Answer:
    values: dict[str, float | None] = field(default_factory=lambda: dict.fromkeys(
        ("pos", "dir", "h", "force")))

    @property
    def complete(self) -> bool:
        return all(v is not None for v in self.values.values())


class Study:
    """The study, one window frame at a time: :meth:`frame` draws the current trial at wall
    time ``now`` and acts on the keys pressed since the last frame."""

    def __init__(self, cfg: SimConfig, records: list[TrialRecord], participant: str,
                 csv_path: Path, window) -> None:
        self.cfg = cfg
        self.clips = [_clip(r) for r in records]
        self.participant = participant
        self.path = csv_path
        self.window = window
        self.index = 0
        self.first_trial = _next_trial_number(csv_path)
        self.done = False
        self.message = ""
        self._start_trial(None)

    def _start_trial(self, now: float | None) -> None:
        self.answer = _Answer()
        self.plays = 0 if now is None else 1  # the first frame drawn starts the first play
        self.play_start = now
        self.shown_at = now
        rec = self.clips[self.index].record
        camera = Camera(target=np.array([rec.hidden.r[0, 0], 0.8, rec.hidden.r[0, 2]]),
                        azimuth=-rec.spec.heading + math.radians(60.0),
                        elevation=math.radians(14.0), distance=4.5)
        self.window.home = camera
        self.window.camera = camera.copy()

    def frame(self, now: float) -> bool:
        """Draw and handle keys; False once the study is over."""
        if self.done:
            return False
        if self.play_start is None:
            self.play_start = self.shown_at = now
            self.plays = 1
        for event in self.window.events():
            self._on(event, now)
            if self.done:
                return False
        clip = self.clips[self.index]
        self.window.overlay = [("top-right", self._panel())]
        self.window.draw(self._snapshot(clip, now - self.play_start))
        return not self.window.closed

    def _on(self, event: str, now: float) -> None:
        name, _, value = event.partition(":")
        if name in self.answer.values:
            self.answer.values[name] = (float(FORCES.index(value)) if name == "force"
                                        else float(value))
            self.message = ""
        elif name == "replay":
            self.play_start = now
            self.plays += 1
        elif name == "clear":
            self.answer = _Answer()
        elif name == "confirm":
            if not self.answer.complete:
                missing = [k for k, v in self.answer.values.items() if v is None]
                self.message = f"answer {', '.join(missing)} first"
                return
            self._write(now)
            self.index += 1
            if self.index == len(self.clips):
                self.done = True
                return
            self._start_trial(now)
        elif name == "quit":
            self.done = True

    def _write(self, now: float) -> None:
        spec = self.clips[self.index].record.spec
        c, a = spec.condition, self.answer.values
        row = [self.participant, self.first_trial + self.index, spec.seed, spec.index,
               f"{c.pos:g}", f"{c.dir:g}", f"{c.h:g}", c.force, f"{a['pos']:g}",
               f"{a['dir']:g}", f"{a['h']:g}", FORCES[int(a["force"])], self.plays - 1,
               f"{now - self.shown_at:.3f}"]
        new = not self.path.exists() or self.path.stat().st_size == 0
        with self.path.open("a", newline="") as f:
            w = csv.writer(f)
            if new:
                w.writerow(STUDY_COLUMNS)
            w.writerow(row)

    def _snapshot(self, clip: _Clip, elapsed: float) -> Snapshot:
        h = clip.record.hidden
        i = min(max(int(elapsed * clip.record.seen.fps), 0), len(h.t) - 1)
        force = point = None
        a = self.answer.values
        if a["pos"] is not None and a["dir"] is not None and a["h"] is not None:
            point, force = self._answer_arrow(clip.record, a)
        return Snapshot(t=float(h.t[i] - h.t[0]), r=h.r[i:i + 1], quat=h.quat[i:i + 1],
                        pose=clip.poses[i], force=force, point=point)

    def _answer_arrow(self, rec: TrialRecord, a) -> tuple[np.ndarray, np.ndarray]:
        """The chosen push drawn where the character stood before it (Figure 9's arrow)."""
        from common import rotations as rot
        from sim.impacts import Impact, impact_geometry

        presets = self.cfg.impacts
        magnitude = (presets.magnitude(FORCES[int(a["force"])]) if a["force"] is not None
                     else (presets.weak + presets.strong) / 2)
        imp = Impact(0.0, magnitude, self.cfg.impacts.duration, a["h"], a["pos"], a["dir"])
        local, f_c = impact_geometry(self.cfg.character, imp)
        r0 = rot.to_matrix(rec.hidden.quat[:1])[0]
        return rec.hidden.r[:1] + (r0 @ local)[None], (r0 @ f_c)[None]

    def _panel(self) -> str:
        a = self.answer.values
        lines = [f"trial {self.index + 1} of {len(self.clips)}   (watched {self.plays}x, "
                 "space: replay)", ""]
        for key, title, options in CHOICES:
            chosen = "?"
            cells = []
            for k, value, words in options:
                mark = a[key] is not None and math.isclose(a[key], value)
                cells.append(f"{'[' if mark else ' '}{k}: {words}{']' if mark else ' '}")
                chosen = words if mark else chosen
            lines.append(f"{title:<12}" + "  ".join(cells) + f"   -> {chosen}")
        lines += ["", "enter: next trial" if self.answer.complete else
                  (self.message or "choose all four, then enter")]
        return "\n".join(lines)


def _next_trial_number(path: Path) -> int:
    """1, or one past the last trial already in the participant's file (sessions append)."""
    if not path.exists() or path.stat().st_size == 0:
        return 1
    rows = read_csv_rows(path, STUDY_COLUMNS)
    return max((int(r["trial"]) for r in rows), default=0) + 1


def run_study(cfg: SimConfig, proto: Protocol, trials: int, participant: str, seed: int,
              out: Path, size: tuple[int, int], keyframes: str | None = None) -> Path:
    """Simulate ``trials`` trials, run the study in a window (the characters posed by the
    keyframe set ``keyframes``), return the CSV's path."""
    from render.window import Window, can_open

    if not participant or any(ch in participant for ch in '/\\:*?"<>|') or participant.strip() \
            != participant:
        raise UserError(f"--participant {participant!r}: use letters, digits, - or _")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot create: {exc.strerror}") from None
    path = out / f"study-{participant}.csv"
    _next_trial_number(path)  # an unreadable file is refused before anyone sits down
    if not can_open():
        raise UserError("experiment study needs a window: no display here (set DISPLAY, "
                        "or run under xvfb-run)")
    print(f"simulating {trials} trials (seed {seed}) ...", flush=True)
    records = run_batch(cfg, proto, study_trials(cfg, proto, trials, seed), keyframes)
    skeleton = KeyframePoser(keyframes).skeleton
    with Window(size, title=f"interact study: {participant}", keys=KEYS, help_text=HELP,
                builder=SceneBuilder(skeleton=skeleton)) as win:
        study = Study(cfg, records, participant, path, win)
        period = 1.0 / FPS
        while study.frame(time.perf_counter()):
            time.sleep(period)
    return path
