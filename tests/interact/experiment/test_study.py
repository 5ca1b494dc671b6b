"""The participant study in a window under X (Xvfb): scripted key presses become the
participant's CSV rows."""

from __future__ import annotations

import csv

import glfw
import pytest

from interact.experiment.study import HELP, KEYS, Study, study_trials
from interact.experiment.trials import run_batch
from render.snapshot import SceneBuilder


@pytest.fixture(scope="module")
def study_records(cfg, short_protocol):
    return run_batch(cfg, short_protocol, study_trials(cfg, short_protocol, 2, seed=11))


def test_scripted_keys_become_the_right_csv_rows(display, cfg, study_records, tmp_path):
    from render.window import Window

    path = tmp_path / "study-p7.csv"
    with Window((240, 180), title="study", keys=KEYS, help_text=HELP,
                builder=SceneBuilder()) as win:
        study = Study(cfg, study_records, "p7", path, win)

        def press(*keys):
            for key in keys:
                win._on_key(win.handle, key, 0, glfw.PRESS, 0)

        t = 100.0
        assert study.frame(t)  # trial 1 starts playing
        press(glfw.KEY_SPACE)
        assert study.frame(t + 1.0)
        press(glfw.KEY_SPACE)  # watched three times in all
        assert study.frame(t + 2.0)
        press(glfw.KEY_3, glfw.KEY_5, glfw.KEY_9)  # 45 left, straight in, 1 m
        assert study.frame(t + 3.0)  # the chosen push is drawn as an arrow
        press(glfw.KEY_ENTER)  # |F| not chosen yet: no answer is taken
        assert study.frame(t + 3.5)
        assert not path.exists() and "force" in study.message
        press(glfw.KEY_S, glfw.KEY_ENTER)
        assert study.frame(t + 4.5)  # trial 2 begins
        assert len(path.read_text().splitlines()) == 2
        press(glfw.KEY_1, glfw.KEY_4, glfw.KEY_7, glfw.KEY_W, glfw.KEY_BACKSPACE)
        press(glfw.KEY_2, glfw.KEY_6, glfw.KEY_8, glfw.KEY_W)
        assert study.frame(t + 6.0)
        press(glfw.KEY_KP_ENTER)
        assert not study.frame(t + 7.0)  # the last answer ends the study
    with path.open() as f:
        rows = list(csv.DictReader(f))
    specs = [r.spec for r in study_records]
    assert [(r["participant"], r["trial"], r["seed"], r["condition"]) for r in rows] == [
        ("p7", "1", str(specs[0].seed), str(specs[0].index)),
        ("p7", "2", str(specs[1].seed), str(specs[1].index))]
    for row, spec in zip(rows, specs, strict=True):
        c = spec.condition
        assert (row["pos"], row["dir"], row["h"], row["force"]) == (
            f"{c.pos:g}", f"{c.dir:g}", f"{c.h:g}", c.force)
    answers = [(r["answer_pos"], r["answer_dir"], r["answer_h"], r["answer_force"],
                r["replays"], r["response_s"]) for r in rows]
    assert answers == [("45", "0", "1", "strong", "2", "4.500"),
                       ("0", "45", "0.5", "weak", "0", "2.500")]
    # a later session of the same participant appends, numbering on
    with Window((64, 48), keys=KEYS, builder=SceneBuilder()) as win:
        assert Study(cfg, study_records[:1], "p7", path, win).first_trial == 3


def test_escape_stops_and_keeps_what_was_answered(display, cfg, study_records, tmp_path):
    from render.window import Window

    path = tmp_path / "study-q.csv"
    with Window((120, 90), keys=KEYS, builder=SceneBuilder()) as win:
        study = Study(cfg, study_records, "q", path, win)
        assert study.frame(0.0)
        for key in (glfw.KEY_2, glfw.KEY_5, glfw.KEY_8, glfw.KEY_W, glfw.KEY_ENTER,
                    glfw.KEY_ESCAPE):
            win._on_key(win.handle, key, 0, glfw.PRESS, 0)
        assert not study.frame(1.0)
    lines = path.read_text().splitlines()
    assert len(lines) == 2 and lines[1].startswith("q,1,")
