"""The animator's loop in the live window: a saved keyframe set is reloaded and shown at once,
a broken one is refused on the HUD while the last good set goes on, and the ghost shows the
set before the reload beside the character."""

from __future__ import annotations

import glfw
import numpy as np

from common.configfile import CONFIG_DIR
from common.watch import POLL_S
from interact.frontend import LiveView
from interact.process import SessionProcess
from interact.session_config import SessionOptions
from render.live_keyframes import SHOW_S, LiveKeyframes
from render.snapshot import Snapshot
from sim.state import BEHAVIOR_NAMES

PAPER = (CONFIG_DIR / "keyframes" / "paper.toml").read_text()
RAISED = PAPER.replace("shoulder_l = [0, 0, 4]", "shoulder_l = [0, 0, 70]")  # stances
BROKEN = RAISED.replace("[correspondence]", "[correspondence", 1)


def _standing(t: float) -> Snapshot:
    return Snapshot(t=t, r=np.array([[0.0, 0.8, 0.0]]), quat=np.array([[1.0, 0, 0, 0]]),
                    rdot=np.zeros((1, 3)), theta=np.zeros((1, 3)),
                    behavior=[BEHAVIOR_NAMES[0]])


def _hud(view: LiveView) -> str:
    return "\n".join(text for _, text in view.win._scene.hud)


def test_a_saved_set_reloads_a_broken_one_is_refused_and_the_ghost_shows_the_old(tmp_path):
    path = tmp_path / "set.toml"
    path.write_text(PAPER)
    now = [0.0]
    live = LiveKeyframes(str(path), clock=lambda: now[0])
    right = np.array([1.0, 0.0, 0.0])
    shoulder = live.poser.skeleton.index("shoulder_l")
    before = live.pose(_standing(0.0), right).pose.local.copy()
    path.write_text(RAISED)
    live.poll()  # within POLL_S of the first look: not yet
    assert live.reloads == 0
    now[0] += POLL_S
    live.poll()
    assert live.reloads == 1 and live.hud() == ["keyframes reloaded: set.toml"]
    after = live.pose(_standing(0.01), right).pose.local.copy()
    turned = np.degrees(2 * np.arccos(np.clip(np.sum(before[0] * after[0], -1), -1, 1)))
    assert turned[shoulder] > 60 and np.delete(turned, shoulder).max() < 1e-6
    now[0] += SHOW_S
    assert live.hud() == []  # the note goes after a while
    path.write_text(BROKEN)
    now[0] += POLL_S
    live.poll()
    assert live.reloads == 1 and "not valid TOML" in live.hud()[0]
    assert "keeping the last good set" in live.hud()[0]
    np.testing.assert_allclose(live.pose(_standing(0.02), right).pose.local, after)
    live.toggle_ghost()
    both = live.pose(_standing(0.03), right)
    assert both.n == 2 and list(both.char_ids()) == [0, 1]
    np.testing.assert_allclose(both.r[1] - both.r[0], [1.8, 0.0, 0.0])
    np.testing.assert_allclose(both.pose.local[0], after[0])
    np.testing.assert_allclose(both.pose.local[1], before[0], atol=1e-12)  # the old set


def test_the_live_window_reloads_the_set_and_keeps_running_on_a_broken_one(tmp_path, cfg,
                                                                           display):
    path = tmp_path / "set.toml"
    path.write_text(PAPER)
    proc = SessionProcess(SessionOptions(sim=cfg, clock="wall")).start()
    try:
        with LiveView(proc, size=(320, 240), visible=False, keyframes=str(path)) as view:
            view.run(0.3)
            shoulder = view.keyframes.poser.skeleton.index("shoulder_l")
            first = view.drawn.pose.local[0, shoulder].copy()
            path.write_text(RAISED)
            view.run(1.0)  # reloaded within a second
            raised = view.drawn.pose.local[0, shoulder].copy()
            assert "keyframes reloaded: set.toml" in _hud(view)
            path.write_text(BROKEN)
            view.run(1.0)
            assert "keyframes NOT reloaded" in _hud(view) and "not valid TOML" in _hud(view)
            kept = view.drawn.pose.local[0, shoulder].copy()
            view.win._on_key(view.win.handle, glfw.KEY_G, 0, glfw.PRESS, 0)
            view.frame()  # a frame draws, then takes the key
            view.frame()  # the next one draws the ghost (however slow frames are)
            ghosted = view.drawn
            assert proc.running and view.win.error == "GL_NO_ERROR"
    finally:
        result = proc.stop()
        proc.close()
    assert result is not None and result.error is None
    angle = np.degrees(2 * np.arccos(min(1.0, abs(float(first @ raised)))))
    assert angle > 60
    np.testing.assert_allclose(kept, raised, atol=1e-9)
    assert ghosted.n == 2 and "ghost: the keyframes before the last reload" in _hud(view)
    np.testing.assert_allclose(ghosted.pose.local[1, shoulder], first, atol=1e-6)
