"""Replaying the last push (interact.last_push): the same reaction again from the same
moment, on the simulated clock bit for bit; posed with an edited keyframe set only the poses
differ; recorded and replayed, a session replays its pushes the same; in the window, P."""

from __future__ import annotations

import time

import glfw
import numpy as np
import pytest

from common.configfile import CONFIG_DIR
from common.watch import POLL_S
from interact.frontend import LiveView, with_window_devices
from interact.process import SessionProcess
from interact.recorder import read_recording
from interact.replay import plan_from_mcap
from interact.session import Session
from interact.session_config import DeviceEntry, SessionOptions
from render.live_keyframes import LiveKeyframes
from render.snapshot import KeyframePoser, Snapshot
from sim.state import BEHAVIOR_NAMES, STATE_NAMES

PUSH = "mock://impacts?t=0.2&magnitude=strong&h=1.0&pos_deg=30&dir_deg=0"
REPLAYS = (1500, 2800)  # ticks of the replay commands: 1.3 s of reaction each
PAPER = (CONFIG_DIR / "keyframes" / "paper.toml").read_text()
RAISED = PAPER.replace("shoulder_l = [0, 0, 4]", "shoulder_l = [0, 0, 70]")


class Watch:
    """A session pushed once and replayed at REPLAYS; every step's state and, every 10 ms
    of simulated time, its pose through a :class:`LiveKeyframes` as the window poses it; the
    set edited on disk once, ``edit_at`` s after the push (None: never)."""

    def __init__(self, cfg, set_path=None, edit_at: float | None = None, record=None,
                 replays: tuple[int, int] = REPLAYS) -> None:
        self.rows: list[tuple[int, int, np.ndarray, np.ndarray | None]] = []
        self.now = [0.0]
        self.set_path = set_path
        self.live = None if set_path is None else LiveKeyframes(str(set_path),
                                                                clock=lambda: self.now[0])
        self.edit_at = edit_at
        opts = SessionOptions(sim=cfg, clock="sim", speed=None,
                              max_ticks=replays[1] + replays[1] - replays[0],
                              trajectory_rate_hz=1000.0, devices=[DeviceEntry(PUSH)],
                              commands_at=[(k, "replay") for k in replays], record=record)
        self.session = Session(opts, on_sample=self.keep)
        self.result = self.session.run()

    def keep(self, s, _applied) -> None:
        lp = self.session.last_push
        body = np.concatenate([s.r[0], s.quat[0], s.rdot[0], s.theta[0], s.theta_dot[0],
                               s.state, s.behavior])
        step = round(s.time / 1e-3)
        if self.live is None:
            self.rows.append((lp.replays, step, body, None))
            return
        if self.edit_at is not None and lp.pushes and not lp.replays \
                and s.time >= lp.t0 + self.edit_at:
            self.set_path.write_text(RAISED)
            self.now[0] += POLL_S
            self.live.poll()
            self.edit_at = None
        self.live.follow(lp.pushes, lp.replays, lp.replaying)
        pose = None
        if step % 10 == 0:
            pose = self.live.pose(_snapshot(s), np.array([1.0, 0.0, 0.0])).pose.local[0]
        self.rows.append((lp.replays, step, body, pose))

    def segment(self, replay: int) -> dict[int, tuple[np.ndarray, np.ndarray | None]]:
        """Step -> (rigid body, pose or None) after ``replay`` replays, from the push on."""
        t0 = round(self.session.last_push.t0 / 1e-3)
        return {k: (b, q) for r, k, b, q in self.rows if r == replay and k > t0}


def _snapshot(s) -> Snapshot:
    return Snapshot(t=s.time, r=s.r.copy(), quat=s.quat.copy(), rdot=s.rdot.copy(),
                    theta=s.theta.copy(), state=[STATE_NAMES[k] for k in s.state.tolist()],
                    behavior=[BEHAVIOR_NAMES[k] for k in s.behavior.tolist()])


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (deg) between the joint rotations of two poses (J, 4)."""
    return np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(a * b, axis=-1)), 0.0, 1.0)))


@pytest.fixture(scope="module")
def edited(cfg, tmp_path_factory):
    path = tmp_path_factory.mktemp("set") / "set.toml"
    path.write_text(PAPER)
    return Watch(cfg, path, edit_at=0.5)


def test_a_replayed_push_is_the_same_reaction_bit_for_bit_twice(edited):
    lp = edited.session.last_push
    assert edited.result.ticks == REPLAYS[1] + 1300 and lp.pushes == 1 and lp.replays == 2
    assert lp.t0 == pytest.approx(0.2, abs=2e-3) and len(lp.wrenches) > 50  # the 0.1 s pulse
    first, again, third = (edited.segment(k) for k in range(3))
    steps = sorted(first)
    assert len(steps) > 1200 and set(steps) <= set(again) and set(steps) <= set(third)
    for k in steps:
        np.testing.assert_array_equal(again[k][0], first[k][0])
        np.testing.assert_array_equal(third[k][0], first[k][0])
    states = {int(first[k][0][-2]) for k in steps}
    assert len(states) > 1  # a reaction: it fell (or stepped) and the state machine went on
    moved = first[steps[-1]][0][:3] - first[steps[0]][0][:3]
    assert np.hypot(moved[0], moved[2]) > 0.1


def test_with_an_edited_set_only_the_poses_differ_and_they_are_the_edited_sets(edited, cfg):
    """The set saved during the first reaction: the replays pose the same motion with it,
    both the same, and as the edited set poses it from the moment the push began."""
    first, again, third = (edited.segment(k) for k in range(3))
    shoulder = edited.live.poser.skeleton.index("shoulder_l")
    steps = sorted(k for k in first if first[k][1] is not None)
    assert len(steps) > 120
    turned = np.array([_angles(first[k][1], again[k][1]) for k in steps])
    assert turned[:, shoulder].max() > 20
    assert np.delete(turned, shoulder, axis=1).max() < 1e-4
    for k in steps:
        np.testing.assert_array_equal(third[k][1], again[k][1])
    # the edited set from the push's pose state, over the first reaction's motion
    ref = KeyframePoser(str(edited.set_path))
    ref.continue_from(edited.live._at_push)
    poses = []  # the reference is stateful: it sees every pose's step, in order
    for k in steps:
        b = first[k][0]
        snap = Snapshot(t=k * 1e-3, r=b[None, :3], quat=b[None, 3:7], rdot=b[None, 7:10],
                        theta=b[None, 10:13], state=[STATE_NAMES[int(b[-2])]],
                        behavior=[BEHAVIOR_NAMES[int(b[-1])]])
        poses.append(ref(snap).local[0])
    np.testing.assert_allclose(np.array(poses), np.array([again[k][1] for k in steps]),
                               atol=1e-12)


def test_a_recorded_session_replays_its_push_replays_the_same(cfg, tmp_path):
    rec, again = tmp_path / "push.mcap", tmp_path / "again.mcap"
    replays = (600, 1000)
    live = Watch(cfg, record=str(rec), replays=replays)
    assert live.result.error is None
    plan = plan_from_mcap(rec)
    assert [c for c in plan.commands_at if c[1] == "replay"] == [(k, "replay") for k in replays]
    replayed = Session(SessionOptions(sim=plan.cfg, n_characters=plan.n_characters,
                                      devices=plan.devices, clock="sim", speed=None,
                                      max_ticks=plan.ticks, commands_at=plan.commands_at,
                                      record=str(again))).run()
    assert replayed.error is None and replayed.ticks == live.result.ticks
    recorded, rerun = (read_recording(p) for p in (rec, again))
    states = recorded.topic("/characters/state")
    assert states == rerun.topic("/characters/state")
    back = [m["tick"] for a, m in zip(states, states[1:], strict=False)
            if m["sim_time"] < a["sim_time"]]
    assert [round(k, -2) for k in back] == list(replays)  # the world went back, twice
    applied = recorded.topic("/forces/applied")
    assert applied == rerun.topic("/forces/applied")
    pushed = {m["tick"] for m in applied if m["characters"]}
    assert any(replays[0] <= k < replays[0] + 200 for k in pushed)  # the replayed push acts
    assert all(not m["routes"] for m in applied if replays[0] <= m["tick"] < replays[1])


def _hud(view: LiveView) -> str:
    return "\n".join(text for _, text in view.win._scene.hud)


def _run_until(view: LiveView, done, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline and view.proc.running
        view.run(0.1)


def test_p_in_the_window_replays_the_last_push(cfg, display):
    """Before any push P says there is none; after the impacts key's first push, P takes
    the world back to it and the HUD says it replays."""
    proc = SessionProcess(with_window_devices(SessionOptions(sim=cfg, clock="wall"))).start()
    press = None
    try:
        with LiveView(proc, size=(320, 240), visible=False) as view:
            def press(key):
                view.win._on_key(view.win.handle, key, 0, glfw.PRESS, 0)

            view.run(0.2)
            press(glfw.KEY_P)
            view.frame()  # a frame draws, then takes the key
            view.frame()  # the next one shows the note (however slow frames are)
            assert "no push to replay yet" in _hud(view)
            press(glfw.KEY_I)  # the paper's impacts: the first 1 s later
            _run_until(view, lambda: view.last.pushes >= 1)
            press(glfw.KEY_I)  # and no more
            push_t = view.last.push_t
            _run_until(view, lambda: view.last.sim_time > push_t + 0.5)
            before = view.last.sim_time
            press(glfw.KEY_P)
            _run_until(view, lambda: view.last.replays == 1)
            assert view.last.sim_time < before
            assert f"replaying the last push (from t = {push_t:.2f} s)" in _hud(view)
            assert proc.running and view.win.error == "GL_NO_ERROR"
    finally:
        result = proc.stop()
        proc.close()
    assert press is not None and result is not None and result.error is None


def test_a_push_longer_than_a_block_of_the_tape_reads_back_as_applied():
    """The last push is kept in blocks of preallocated rows: every tick of a push spanning
    several blocks reads back as the router applied it (characters pushed, their force,
    point and couple), none from the block before."""
    from interact.last_push import _Tape
    from interact.router import Applied

    tape, ticks = _Tape(3, 1), []
    rng = np.random.default_rng(5)
    for k in range(2 * _Tape.BLOCK + 7):
        w = rng.normal(size=(3, 3, 3))
        w[:, k % 3] = 0.0  # one character not pushed in each tick
        a = Applied.of(route_force=np.zeros((1, 3)), route_point=np.zeros((1, 3)),
                       route_active=np.zeros(1, bool), route_character=np.zeros(1, np.int64),
                       force=w[0], point=w[1], torque=w[2], dt=0.001)
        tape.append(a)
        ticks.append(w)
    assert len(tape) == 2 * _Tape.BLOCK + 7
    for k in (0, _Tape.BLOCK - 1, _Tape.BLOCK, 2 * _Tape.BLOCK + 6):
        ids, force, point, torque = tape[k]
        pushed = [c for c in range(3) if c != k % 3]
        assert ids.tolist() == pushed
        assert np.array_equal(force, ticks[k][0][pushed])
        assert np.array_equal(point, ticks[k][1][pushed])
        assert np.array_equal(torque, ticks[k][2][pushed])
