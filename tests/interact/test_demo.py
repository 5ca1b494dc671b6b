"""`interact demo`: the window when a display takes one, else the headless run as before."""

from __future__ import annotations

import argparse

import pytest

from interact.commands import demo
from interact.frontend import IMPACTS_URL, LiveView


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    demo.register(parser.add_subparsers())
    return parser.parse_args(["demo", *argv])


def test_the_choice_of_window_or_headless(display, monkeypatch):
    assert demo.use_window(_args())  # a display that opens windows
    assert not demo.use_window(_args("--headless"))
    monkeypatch.setenv("DISPLAY", ":4321")  # set, but no X server there
    assert not demo.use_window(_args())
    monkeypatch.delenv("DISPLAY")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert not demo.use_window(_args())


def test_without_a_display_the_demo_runs_headless(tmp_path, cli):
    r = cli("demo", "--no-video", "--duration", "1.5", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("interact demo: 6 characters of ")
    assert lines[0].endswith(", 1.5 s simulated, one impact each at t = 1 s")
    assert [ln.strip() for ln in lines[1::2]] == [f"{label} ({spec})"
                                                   for label, spec in demo.DEMO_IMPACTS]
    assert all(ln.startswith(f"    character {i}: ") for i, ln in enumerate(lines[2::2]))
    assert len(lines) == 13 and not list(tmp_path.iterdir())  # --no-video: nothing written


def test_with_a_display_the_demo_opens_the_live_window(tmp_path, display, monkeypatch,
                                                       capsys):
    frames: list[LiveView] = []
    huds: list[str] = []
    frame = LiveView.frame

    def counted(view: LiveView) -> None:  # watch the real frame loop
        frames.append(view)
        frame(view)
        huds.append("\n".join(text for _, text in view.win._scene.hud))

    monkeypatch.setattr(LiveView, "frame", counted)
    assert demo.run(_args("--duration", "1.5", "--out", str(tmp_path))) == 0
    out = capsys.readouterr().out
    assert out.startswith("interact demo: one character of ") and "in a window" in out
    assert "stopped: duration" in out
    assert f"device 1 {IMPACTS_URL}: 0 samples" in out  # the key's device, never pressed
    view = frames[-1]
    assert view.frames >= 1 and view.win.closed  # it drew the session (as often as it could)
    assert view.last.r.shape == (1, 3) and view.impacts == [1]
    # the HUD says which keys do what
    assert all(line in huds[-1] for line in demo.HINT)
    assert "i: impacts" in huds[-1] and "paper's impacts (I): off" in huds[-1]
    assert not list(tmp_path.iterdir())  # the headless outputs are not made


@pytest.mark.parametrize("bad", ["0", "-1"])
def test_a_bad_duration_is_one_line(cli, bad):
    r = cli("demo", "--duration", bad)
    assert r.returncode == 2 and r.stderr.strip() == f"interact: error: --duration {bad}: " \
                                                     "must be > 0"
