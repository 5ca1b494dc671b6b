"""Live editing of the session config: a saved file is read again and its live settings go to
the running session (the same world as one started with them, recorded and replayed alike);
the tables that need a restart are named; a broken file is refused on the HUD while the
last good config goes on."""

from __future__ import annotations

import re

import numpy as np
import pytest

from common.configfile import CONFIG_DIR
from common.watch import POLL_S
from interact.frontend import LiveView
from interact.live_config import LiveConfig, command_text, config_command
from interact.process import SessionProcess
from interact.recorder import read_recording
from interact.replay import plan_from_mcap
from interact.session import Session
from interact.session_config import DeviceEntry, SessionOptions, load_session_config

PAPER = (CONFIG_DIR / "paper.toml").read_text()
PUSH = "mock://impacts?t=0.2&magnitude=strong&h=1.0&pos_deg=0&dir_deg=0"


def _set(text: str, key: str, value: str) -> str:
    """``text`` with the (first, uncommented) ``key = ...`` line set to ``value``."""
    out, n = re.subn(rf"(?m)^{key} = [^#\n]*", f"{key} = {value}  ", text, count=1)
    assert n == 1, key
    return out


GAINS = _set(_set(PAPER, "max_leg_force", "120.0"), "fallen_wait", "0.2")  # controller, ai
HEAVIER = _set(GAINS, "mass", "55.0")  # a [character] setting: the model's
BROKEN = GAINS.replace("[controller]", "[controller", 1)


def _run(cfg, commands=(), record=None, ticks=1500):
    """States (every 10 ms) of a session pushed at 0.2 s, with ``commands`` at their ticks."""
    rows = []
    opts = SessionOptions(sim=cfg, clock="sim", speed=None, max_ticks=ticks,
                          devices=[DeviceEntry(PUSH)], commands_at=list(commands),
                          record=record)
    Session(opts, on_sample=lambda s, _a: rows.append(
        np.concatenate([s.r.ravel(), s.quat.ravel(), s.rdot.ravel(), s.state]))).run()
    return np.array(rows)


def test_a_config_command_gives_the_world_a_session_started_with_it(tmp_path):
    """The new controller and AI settings at tick 0 of a running session: bit for bit the
    session started with them, and not the one without; recorded, it replays the same."""
    paper = load_session_config(None, PAPER, "paper")[0]
    gains = load_session_config(None, GAINS, "gains")[0]
    rec = tmp_path / "config.mcap"
    changed = _run(paper, [(0, config_command(GAINS))], record=str(rec))
    np.testing.assert_array_equal(changed, _run(gains))
    assert not np.array_equal(changed, _run(paper))
    plan = plan_from_mcap(rec)
    assert [command_text(c) for _, c in plan.commands_at] == [GAINS]
    again = tmp_path / "again.mcap"
    Session(SessionOptions(sim=plan.cfg, devices=plan.devices, clock="sim", speed=None,
                           max_ticks=plan.ticks, commands_at=plan.commands_at,
                           record=str(again))).run()
    assert read_recording(rec).topic("/characters/state") == \
        read_recording(again).topic("/characters/state")


def test_a_config_that_needs_a_new_world_is_named_and_the_rest_applied(tmp_path):
    path = tmp_path / "session.toml"
    path.write_text(PAPER)
    now = [0.0]
    live = LiveConfig(load_session_config(str(path))[0], clock=lambda: now[0])
    assert live.poll() is None  # nothing saved yet
    path.write_text(HEAVIER + "\n[session]\nflush_ms = 20\n")
    now[0] += POLL_S
    cmd = live.poll()
    assert command_text(cmd) == path.read_text()
    assert live.hud() == ["config reloaded (session.toml): [controller], [ai] applied; not "
                          "until a restart: [character], [session]"]
    assert live.cfg.controller.max_leg_force == 120.0 and live.cfg.character.mass == 40.0
    path.write_text(HEAVIER)  # the same again, less [session]: what runs still differs
    now[0] += POLL_S
    assert live.poll() is not None
    assert live.hud() == ["config reloaded (session.toml): not until a restart: [character]"]
    path.write_text(BROKEN)
    now[0] += POLL_S
    assert live.poll() is None
    (line,) = live.hud()
    assert line.startswith("config NOT reloaded, keeping the last good one: ")
    assert "session.toml" in line and "\n" not in line
    path.write_text(_set(HEAVIER, "max_leg_force", "-5.0"))  # out of range
    now[0] += POLL_S
    assert live.poll() is None and "max_leg_force" in live.hud()[0]
    assert live.cfg.controller.max_leg_force == 120.0  # the last good one


def test_a_recorded_config_is_not_watched():
    cfg = load_session_config(None, PAPER, "push.mcap (recorded config)")[0]
    assert LiveConfig(cfg).path is None


def _hud(view: LiveView) -> str:
    return "\n".join(text for _, text in view.win._scene.hud)


def test_the_live_window_reloads_the_config_and_keeps_running_on_a_broken_one(tmp_path,
                                                                             display):
    path, rec = tmp_path / "session.toml", tmp_path / "live.mcap"
    path.write_text(PAPER)
    cfg = load_session_config(str(path))[0]
    proc = SessionProcess(SessionOptions(sim=cfg, clock="wall", record=str(rec))).start()
    try:
        with LiveView(proc, size=(320, 240), visible=False) as view:
            view.run(0.3)
            path.write_text(HEAVIER)
            view.run(1.0)  # read within a second
            assert "config reloaded (session.toml): [controller], [ai] applied; not until " \
                   "a restart: [character]" in _hud(view)
            path.write_text(BROKEN)
            view.run(1.0)
            assert "config NOT reloaded, keeping the last good one:" in _hud(view)
            assert proc.running and view.win.error == "GL_NO_ERROR"
    finally:
        result = proc.stop()
        proc.close()
    assert result is not None and result.error is None
    events = read_recording(rec).topic("/session/events")
    sent = [command_text(e["message"]) for e in events if e["kind"] == "command"]
    assert sent == [HEAVIER]  # the broken one never reached the session
    assert not [e for e in events if e["kind"] == "error"]


@pytest.fixture(autouse=True)
def _paper_is_what_the_tests_edit():
    assert load_session_config(None, PAPER, "paper")[0].controller.max_leg_force != 120.0
