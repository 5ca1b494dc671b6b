"""The live session's window (under Xvfb), driven through its own callbacks: the impacts key
starts and stops the paper's experiment on the live character, recorded and replayable;
the HUD says PAUSED once, as the session says."""

from __future__ import annotations

import time

import glfw
import numpy as np
import pytest

from common.impacts import read_impact_presets
from devices.mock import FIG9_DIR_DEG, FIG9_H, FIG9_POS_DEG
from interact.frontend import (
    IMPACTS_LABEL,
    LiveView,
    mouse_feeds,
    status_lines,
    with_window_devices,
)
from interact.process import SessionProcess
from interact.recorder import read_recording
from interact.session_config import SessionOptions
from tests.interact.channel_checks import rerecorded

FAST_IMPACTS = "mock://random-impacts?start=0.2&interval=0.5&seed=4"  # the key's, sooner


def _frames_until(view: LiveView, done, cap_s: float = 60.0) -> None:
    """Draw frames until ``done(view.last)`` holds for the latest snapshot (what the
    session did, not how long the machine took; ``cap_s`` bounds a hang)."""
    deadline = time.monotonic() + cap_s
    while view.last is None or not done(view.last):
        assert time.monotonic() < deadline, "the session never showed it"
        view.frame()
        time.sleep(0.005)


def _press(view: LiveView, key: int, done) -> None:
    view.win._on_key(view.win.handle, key, 0, glfw.PRESS, 0)
    _frames_until(view, done)


def test_the_impacts_key_runs_the_papers_experiment_on_the_live_character(tmp_path, cfg,
                                                                          display):
    rec = tmp_path / "impacts.mcap"
    opts = with_window_devices(SessionOptions(sim=cfg, clock="wall", record=str(rec)),
                               impacts_url=FAST_IMPACTS)
    assert [(e.url, e.armed_by) for e in opts.devices] == [("mouse://default", None),
                                                           (FAST_IMPACTS, "impacts")]
    proc = SessionProcess(opts, feeds=mouse_feeds(opts)).start()
    try:
        with LiveView(proc, size=(320, 240), visible=False) as view:
            _frames_until(view, lambda s: True)
            assert view.last.device_off[1] and f"{IMPACTS_LABEL}: off" in \
                status_lines(view.last, view.labels)
            _press(view, glfw.KEY_I, lambda s: not s.device_off[1] and s.connected[1])
            on = view.last
            # impacts 0.2 s and 0.7 s after the key: 0.8 s of session time is at least as
            # much wall time (a loaded machine drops ticks, it does not add them)
            _frames_until(view, lambda s: s.sim_time > on.sim_time + 0.8)
            _press(view, glfw.KEY_SPACE, lambda s: s.paused)  # pause: the HUD says so, once
            paused = view.last
            hud = "\n".join(text for _, text in view.win._scene.hud)
            _press(view, glfw.KEY_SPACE, lambda s: not s.paused)
            _press(view, glfw.KEY_I, lambda s: s.device_off[1])  # off again
            off = view.last
            assert view.frames > 0
    finally:
        result = proc.stop()
        proc.close()
    assert result is not None and result.error is None
    assert not on.device_off[1] and on.connected[1]
    assert paused.paused and view.win.paused is False and hud.count("PAUSED") == 1
    assert off.device_off[1]
    got = read_recording(rec)
    cmds = [(e["tick"], e["message"]) for e in got.topic("/session/events")
            if e["kind"] == "command"]
    assert [c for _, c in cmds] == ["impacts", "pause", "resume", "impacts"]
    t_on, t_off = cmds[0][0], cmds[-1][0]
    samples = got.topic("/devices/1/samples")  # recorded like any device, only while on
    assert samples and all(t_on <= s["tick"] <= t_off for s in samples)
    hits = {}
    for s in samples:
        if "impact" in s.get("extras", {}):
            hits.setdefault(s["extras"]["impact"], s)
    assert {0, 1} <= set(hits)
    presets = read_impact_presets()
    for s in hits.values():  # Figure 9 conditions
        ex = s["extras"]
        assert ex["pos_deg"] in FIG9_POS_DEG and ex["dir_deg"] in FIG9_DIR_DEG
        assert ex["h"] in FIG9_H and ex["magnitude"] == presets.magnitude(ex["strength"])
    # 0.2 s after the key on the device's own clock (it opened on the key's command)
    assert hits[0]["tick"] > t_on and hits[0]["t_device"] == pytest.approx(0.2, abs=1e-3)
    # routed like any other device: the impact's force on character 0
    pushed = [r for m in got.topic("/forces/applied") for r in m["routes"] if r["device"] == 1]
    mags = {round(float(np.linalg.norm(r["force"]))) for r in pushed}
    assert round(hits[0]["extras"]["magnitude"]) in mags and all(r["character"] == 0
                                                                 for r in pushed)
    # and the recording replays: the same key presses, the same impacts, the same motion
    def states(recording):  # by tick: ``t`` is wall time in the live session
        return {m["tick"]: m["characters"] for m in recording.topic("/characters/state")}

    assert states(got) == states(rerecorded(rec, tmp_path / "again.mcap")) and len(states(got)) > 0


def test_the_overlay_shows_the_live_sessions_contacts_and_the_o_key_hides_it(cfg, display):
    """The contacts reach the window through the shared-memory snapshot: standing, the
    floor carries the character's weight at its feet and the centre of pressure is drawn;
    O turns the overlay off (the window's own key: no command to the session)."""
    proc = SessionProcess(SessionOptions(sim=cfg, clock="wall")).start()
    try:
        with LiveView(proc, size=(320, 240), visible=False, overlay=True) as view:
            _frames_until(view, lambda s: s.floor_fn[0] > 0)
            _frames_until(view, lambda s: True)  # drawn from a snapshot with the contacts
            seen = view.drawn.contacts
            shown = view.win._scene
            view.win._on_key(view.win.handle, glfw.KEY_O, 0, glfw.PRESS, 0)
            view.frame()
            hidden = view.win._scene
    finally:
        result = proc.stop()
        proc.close()
    assert result is not None and result.error is None
    weight = cfg.character.mass * cfg.world.gravity
    assert seen.normal[0] == pytest.approx(weight, rel=0.1)
    assert (np.linalg.norm(seen.force[0], axis=1) > 0).sum() == 2  # the feet capsule's ends
    assert np.allclose(seen.point[0, :2, 1], 0.0, atol=5e-3)
    assert len(shown.overlay) == 2 and len(shown.on_top) > 2  # body; contacts, CoP, region
    assert len(hidden.overlay) == 0 and len(hidden.on_top) == 0
