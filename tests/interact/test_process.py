"""The session in its own process: shared-memory snapshots, commands, and mouse pokes from
the window's process reaching the character (mouse:// feeds over a queue)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from devices.drivers.mouse import Poke
from interact.loop_snapshot import SnapshotBuffer
from interact.process import SessionProcess
from interact.recorder import read_recording
from interact.session import Session
from interact.session_config import DeviceEntry, SessionOptions
from sim.state import CharacterState


def _until(fn, timeout: float = 60.0):  # a bound on a hang only: a loaded machine is slower
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = fn()
        if v:
            return v
        time.sleep(0.005)
    raise AssertionError("timed out")


def test_snapshot_buffer_round_trip():
    buf = SnapshotBuffer(2, 1)
    other = SnapshotBuffer(2, 1, name=buf.name, create=False)
    try:
        assert other.read() is None  # nothing published yet
        z = np.zeros((2, 3))
        st = CharacterState(time=1.5, r=np.array([[1.0, 0.8, 0], [3, 0.8, 0]]), rdot=z,
                            theta=z + 0.1, theta_dot=z, quat=np.tile([1.0, 0, 0, 0], (2, 1)),
                            rot=np.tile(np.eye(3), (2, 1, 1)), omega=z,
                            state=np.array([0, 2]), behavior=np.array([0, 1]))
        buf.publish(tick=1500, sim_time=1.5, state=st, force=z + [0, 0, -5], point=z,
                    connected=np.array([True]), device_rate_hz=np.array([1000.0]),
                    route_force=np.zeros((1, 3)), route_point=np.zeros((1, 3)),
                    route_character=np.array([1]), route_active=np.array([False]),
                    loop_rate_hz=999.5, lateness_p99_us=12.0, overruns=3, paused=False,
                    status={"devices": [{"name": "mock://x"}]})
        s = other.read()
        assert s.tick == 1500 and s.sim_time == 1.5 and s.overruns == 3 and s.running
        np.testing.assert_array_equal(s.r, st.r)
        assert s.state.tolist() == [0, 2] and s.force[1, 2] == -5
        assert s.status["devices"][0]["name"] == "mock://x"
        buf.mark_stopped()
        assert not other.read().running
    finally:
        other.close()
        buf.close()


def test_session_process_snapshots_commands_and_mouse(tmp_path, cfg):
    rec = tmp_path / "mouse.mcap"
    opts = SessionOptions(sim=cfg, n_characters=2, clock="wall", duration=20.0,
                          record=str(rec), devices=[DeviceEntry("mouse://default")])
    proc = SessionProcess(opts, feeds=["default"]).start()
    try:
        first = _until(proc.snapshot)
        # the frequency counter reads after the first second
        later = _until(lambda: (s := proc.snapshot()) and s.loop_rate_hz > 0 and s)
        assert later.sim_time > first.sim_time and later.tick > first.tick
        assert later.sim_time == pytest.approx(later.tick * cfg.world.dt)  # one step a tick
        assert later.status["devices"][0]["name"] == "mouse://default"
        assert not later.force.any()
        # a poke on character 1's chest, as the window's Poker sends it
        q = proc.feed_queue("default")
        q.put(Poke(time.perf_counter_ns(), 1, (0.0, 0.3, 0.12), (0.0, 0.0, -40.0)))
        pushed = _until(lambda: (s := proc.snapshot()) and s.force[1, 2] == -40.0 and s)
        assert not pushed.force[0].any()
        np.testing.assert_allclose(pushed.point[1][[0, 2]], pushed.r[1][[0, 2]] + [0, 0.12],
                                   atol=0.02)
        q.put(Poke(time.perf_counter_ns(), 1, (0.0, 0.3, 0.12), (0.0, 0.0, 0.0)))  # release
        _until(lambda: (s := proc.snapshot()) and not s.force.any())
        # pause: the loop runs on, the world does not; resume
        proc.send("pause")
        paused = _until(lambda: (s := proc.snapshot()) and s.paused and s)
        still = _until(lambda: (s := proc.snapshot()) and s.tick > paused.tick + 50 and s)
        assert still.sim_time == paused.sim_time  # 50 ticks later, the world has not moved
        proc.send("resume")
        _until(lambda: (s := proc.snapshot()) and s.sim_time > still.sim_time)
        result = proc.stop()
    finally:
        proc.close()
    assert result.stop_reason == "stop command"
    assert result.steps < result.ticks  # the paused ticks did not step the world
    r = read_recording(rec)
    pokes = [s for s in r.topic("/devices/0/samples") if s["valid"]]
    assert len(pokes) == 2 and pokes[0]["extras"] == {
        "character": 1, "point_body": [0.0, 0.3, 0.12], "frame": "world"}
    commands = [e["message"] for e in r.topic("/session/events") if e["kind"] == "command"]
    assert commands == ["pause", "resume"]


def test_the_loop_writes_a_snapshot_only_when_a_reader_asked_for_one(cfg):
    """No reader, no snapshot work in the ticks; a request is answered by the next tick
    (no sooner than ``snapshot_every`` after the last one), two requests before it by one
    snapshot, and the session's end writes its last one."""
    buf = SnapshotBuffer(1, 0)
    reader = SnapshotBuffer(1, 0, name=buf.name, create=False)
    seen: dict[int, int] = {}  # tick the loop had run -> snapshots written so far

    def hook(session) -> None:
        seen[session.tick] = int(reader._hi[0]) // 2
        if session.tick in (100, 102, 103, 300):
            reader._hi[11] += 1  # what read(fresh_s=...) does, without waiting

    try:
        opts = SessionOptions(sim=cfg, clock="sim", speed=None, max_ticks=400)
        Session(opts, snapshot=buf, on_tick=hook).run()
        assert seen[100] == 0 and max(seen) == 400
        assert not buf.wanted()
        # 100 -> written in tick 101; 102 and 103 -> one, at 105 (4 ticks after 101); 300 -> 301
        assert [t for t in range(2, 401) if seen[t] > seen[t - 1]] == [101, 105, 301]
        last = reader.read()
        assert last.tick == 400 and not last.running and int(reader._hi[0]) == 2 * 4
    finally:
        reader.close()
        buf.close()


def test_a_fresh_read_waits_for_the_snapshot_it_asked_for():
    """``read(fresh_s=...)`` asks, then returns a snapshot written after the asking; with no
    writer answering it gives up after ``fresh_s`` with the last one there."""
    import threading

    buf = SnapshotBuffer(1, 1)
    reader = SnapshotBuffer(1, 1, name=buf.name, create=False)
    z = np.zeros((1, 3))
    state = CharacterState(time=0.0, r=z, rdot=z, theta=z, theta_dot=z,
                           quat=np.array([[1.0, 0, 0, 0]]), rot=np.eye(3)[None], omega=z,
                           state=np.zeros(1, np.int64), behavior=np.zeros(1, np.int64))
    kw = dict(sim_time=0.0, state=state, force=np.zeros((1, 3)), point=np.zeros((1, 3)),
              connected=np.ones(1), device_rate_hz=np.zeros(1), route_force=np.zeros((1, 3)),
              route_point=np.zeros((1, 3)), route_character=np.zeros(1, np.int64),
              route_active=np.zeros(1, bool), loop_rate_hz=0.0, lateness_p99_us=0.0,
              overruns=0, paused=False)
    stop = threading.Event()

    def loop() -> None:  # a writer that answers requests, as the session's loop does
        tick = 0
        while not stop.is_set():
            tick += 1
            if buf.wanted():
                buf.publish(tick=tick, **kw)
            time.sleep(1e-3)

    try:
        assert reader.read(fresh_s=0.01) is None  # nobody writes yet
        buf.publish(tick=-1, **kw)
        assert reader.read(fresh_s=0.01).tick == -1  # still nobody answers: the last one
        writer = threading.Thread(target=loop)
        writer.start()
        try:
            ticks = [reader.read(fresh_s=1.0).tick for _ in range(3)]
        finally:
            stop.set()
            writer.join()
        assert ticks[0] > 0 and ticks[0] < ticks[1] < ticks[2]
    finally:
        reader.close()
        buf.close()


def test_a_command_is_taken_the_tick_after_it_is_counted_and_the_queue_is_left_alone_until(
        cfg):
    """The loop reads the parent's command count in the snapshot's header every tick and
    goes to the queue only when it is behind it: no queue call in a tick without a command,
    a counted command acts in the next tick, one not yet through the queue on a later one."""
    import queue

    class Counted(queue.Queue):
        calls = 0

        def get_nowait(self):
            Counted.calls += 1
            return super().get_nowait()

    buf = SnapshotBuffer(1, 0)
    parent = SnapshotBuffer(1, 0, name=buf.name, create=False)
    commands = Counted()
    seen: dict[int, tuple[bool, int]] = {}

    def hook(session) -> None:
        seen[session.tick] = (session.paused, Counted.calls)
        if session.tick == 100:
            commands.put("pause")
            parent.command_sent()
        if session.tick == 200:  # counted before it is in the queue: taken once it is
            parent.command_sent()
        if session.tick == 203:
            commands.put("resume")

    try:
        opts = SessionOptions(sim=cfg, clock="sim", speed=None, max_ticks=300)
        Session(opts, snapshot=buf, commands=commands, on_tick=hook).run()
    finally:
        parent.close()
        buf.close()
    assert seen[100] == (False, 0) and seen[101] == (True, 1)  # no queue call before it
    assert seen[200] == (True, 1)
    assert [seen[t][1] for t in (201, 202, 203)] == [2, 3, 4]  # counted, not there yet
    assert seen[204] == (False, 5) and seen[300] == (False, 5)
