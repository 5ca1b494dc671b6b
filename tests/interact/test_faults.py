"""Faults: a device that vanishes and returns, a device that floods, a loop that stalls, a disk
that fills up. The session goes on (or ends cleanly with what it had), and says what happened."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from interact.recorder import read_recording
from interact.replay import plan_from_mcap
from interact.session import Session, run_session
from interact.session_config import DeviceEntry, RecordSettings, SessionOptions
from tests.interact.channel_checks import validate_recording


def _start_emulator(link: str, repo) -> subprocess.Popen:
    """``interact emulate bota`` in its own process, ready once it prints its port."""
    p = subprocess.Popen([sys.executable, "-m", "interact", "emulate", "bota", "--link", link],
                         cwd=repo, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = p.stdout.readline()
    assert "bota emulator on" in line, line
    return p


def test_emulated_serial_sensor_killed_and_restarted(tmp_path, cfg, repo):
    """A Bota sensor (its emulator on a pty, in another process) in a
    real-time session: its forces reach the world; SIGKILL of the emulator does not stop the
    session, the recording marks the gap, and a restarted emulator is reconnected."""
    link = str(tmp_path / "ttyBOTA")
    emu = _start_emulator(link, repo)
    rec = tmp_path / "serial.mcap"
    # Each step waits for what the session has seen, counted on its own clock (ticks and
    # samples), never for wall time: under load it only takes longer. The duration is a cap.
    opts = SessionOptions(sim=cfg, clock="wall", duration=120.0, record=str(rec), devices=[
        DeviceEntry(f"bota://{link}?sinc=100")])
    timeline: dict[str, int] = {}
    seen = {k: threading.Event() for k in ("flowing", "gone")}
    marks: dict[str, int] = {}

    def watch(s: Session) -> None:
        slot = s.slots[0]
        if slot.dev is None:
            return
        counters = slot.dev.counters
        if counters.samples >= 300:
            seen["flowing"].set()
        if "killed" in timeline and slot.down_since is not None:
            seen["gone"].set()
        if "restarted" in timeline and counters.reconnects >= 1 and slot.down_since is None:
            marks.setdefault("back", counters.samples)
            if counters.samples >= marks["back"] + 300:  # 300 samples after the reconnect
                s.stop("enough")

    session = Session(opts, on_tick=watch)

    def kill_and_restart():
        nonlocal emu
        seen["flowing"].wait(60)
        timeline["killed"] = time.perf_counter_ns() - session.t0_ns
        emu.kill()  # SIGKILL: the pty's far end is gone
        emu.wait()
        seen["gone"].wait(60)
        emu = _start_emulator(link, repo)
        timeline["restarted"] = time.perf_counter_ns() - session.t0_ns

    t = threading.Thread(target=kill_and_restart)
    t.start()
    try:
        result = session.run()
    finally:
        t.join()
        emu.terminate()
        emu.wait(5)
    assert result.stop_reason == "enough" and result.error is None
    dev = result.devices[0]
    assert dev["disconnects"] == 1 and dev["reconnects"] == 1 and dev["applied"] > 0
    r = read_recording(rec)
    assert validate_recording(rec)["/session/events"] >= 4  # reconnected has gap_s, t_event
    events = {e["kind"]: e for e in r.topic("/session/events") if e.get("device") == 0}
    gone, back = events["disconnected"], events["reconnected"]
    # in order: killed, then seen gone, restarted, then back; the gap is what lay between
    assert timeline["killed"] <= gone["t"] * 1e9 < timeline["restarted"] < back["t"] * 1e9
    assert back["gap_s"] == pytest.approx(back["t"] - gone["t"], abs=2e-3)  # a tick or two
    samples = r.topic("/devices/0/samples")
    ticks = np.array([s["tick"] for s in samples])
    assert np.count_nonzero(ticks < gone["tick"]) > 0  # it streamed before the kill ...
    assert np.count_nonzero(ticks > back["tick"]) > 0  # ... and after the restart
    assert not np.any((ticks > gone["tick"]) & (ticks < back["tick"]))  # the gap is empty
    # the forces reach the world: while the sensor is there, the impulse of its samples
    # (each held until the next) is what the world got; none while it is gone
    applied = r.topic("/forces/applied")
    assert all(m["routes"] == [] for m in applied if gone["tick"] <= m["tick"] < back["tick"])
    for lo, hi in ((0, gone["tick"]), (back["tick"], max(ticks) - 1)):
        mine = [s for s in samples if s["valid"] and lo <= s["tick"] < hi]
        t = np.array([s["t_arrival_ns"] for s in mine]) * 1e-9
        fz = np.array([s["force"][2] for s in mine])
        device = float((fz[:-1] * np.diff(t)).sum())
        world = sum(e["impulse"][2] for m in applied if lo <= m["tick"] < hi
                    for e in m["routes"])
        # the last sample is held on until the loop hears of the loss (at most hold_s)
        assert -0.02 * abs(device) <= (world - device) * np.sign(device) \
            <= 0.02 * abs(device) + abs(fz[-1]) * 0.25
    last = [s["force"] for s in samples if s["valid"]]
    assert np.abs(np.array(last)[:, 2]).max() > 5  # Fz ~ 10 N: a real signal


def test_flooding_device_is_bounded_and_counted(cfg):
    """A device faster than the loop: its queue never grows past its bound, drops are
    counted, the newest sample is still applied, and the loop keeps time."""
    # 20 samples arrive per 1 ms tick; the device holds at most 8 between polls
    opts = SessionOptions(sim=cfg, clock="wall", duration=1.5, devices=[
        DeviceEntry("mock://constant?rate=20000&queue=8&force=0,0,-5")])
    peak = [0]

    def watch(s):
        peak[0] = max(peak[0], len(s.slots[0].dev.queue))

    result = Session(opts, on_tick=watch).run()
    dev = result.devices[0]
    assert peak[0] <= 8
    assert dev["dropped"] > 0.4 * dev["samples"] > 5_000  # most are dropped, and counted
    assert dev["applied"] > 0.5 * result.ticks  # the newest sample of a tick acts
    assert result.stop_reason == "duration"
    assert result.ticks + result.loop["dropped"] > 1450  # the loop kept its schedule


def test_flood_recording_keeps_what_was_applied(tmp_path, cfg):
    """More samples per tick than ``max_samples_per_tick``: the newest are applied and
    written, the rest are counted; so the recording still replays to its own forces."""
    rec = tmp_path / "flood.mcap"
    opts = SessionOptions(sim=cfg, clock="sim", speed=None, duration=0.2, record=str(rec),
                          devices=[DeviceEntry("mock://sine?rate=100000&amplitude=0,0,50")],
                          rec=RecordSettings(max_samples_per_tick=50))
    result = Session(opts).run()
    assert result.devices[0]["not_recorded"] > 0
    per_tick: dict[int, list] = {}
    for s in read_recording(rec).topic("/devices/0/samples"):
        per_tick.setdefault(s["tick"], []).append(s)
    assert max(len(v) for v in per_tick.values()) == 50
    plan = plan_from_mcap(rec)
    again = tmp_path / "again.mcap"
    run_session(SessionOptions(sim=plan.cfg, devices=plan.devices, clock="sim", speed=None,
                               max_ticks=plan.ticks, record=str(again)))
    assert read_recording(rec).topic("/forces/applied") == \
        read_recording(again).topic("/forces/applied")


def test_overrun_policy_catches_up_then_drops(tmp_path, cfg):
    """A 60 ms stall: up to max_catchup late ticks run back to back, the rest are dropped
    and counted, an overrun event is recorded, and the loop is on time again afterwards."""
    rec = tmp_path / "stall.mcap"
    opts = SessionOptions(sim=cfg, clock="wall", duration=1.5, record=str(rec))
    stalled = []

    def stall(s):
        if s.tick == 500 and not stalled:
            stalled.append(True)
            time.sleep(0.06)

    result = Session(opts, on_tick=stall).run()
    lp = result.loop
    # every due tick either ran or was dropped (other programs may add stalls of their own)
    assert result.ticks + lp["dropped"] in range(1450, 1502)
    assert result.steps == result.ticks
    ev = {e["tick"]: e for e in read_recording(rec).topic("/session/events")
          if e["kind"] == "overrun"}
    stall = ev[500]  # the tick after the stall: >= 59 ticks behind, 10 caught up, the rest dropped
    words = stall["message"].split()
    dropped, late_us = int(words[0]), float(words[3])
    assert dropped >= 45 and "ticks dropped" in stall["message"]
    # what is left after dropping is exactly the catch-up: max_catchup periods (and less
    # than one more), however long the stall was
    assert 10_000 <= late_us < 11_000 + 1
    assert lp["dropped"] >= dropped


def test_disk_full_mid_session_ends_cleanly(tmp_path, repo):
    """The recording hits the file size limit (EFBIG, as ENOSPC would): a one-line error,
    the session stops cleanly, and the file holds what was written before."""
    rec = tmp_path / "full.mcap"

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))

    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    r = subprocess.run([sys.executable, "-m", "interact", "run", "--headless", "--quiet",
                        "--duration", "20", "--device", "mock://sine?amplitude=0,0,20",
                        "--record", str(rec)], cwd=repo, capture_output=True, text=True,
                       timeout=60, preexec_fn=limit, env=env)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "File too large" in lines[0] and str(rec) in lines[0]
    got = read_recording(rec)
    assert got.truncated and len(got.topic("/devices/0/samples")) > 100


def test_unwritable_recording_path_is_refused_at_start(tmp_path, cli):
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = cli("run", "--headless", "--sim-clock", "--duration", "1", "--record",
            blocker / "x.mcap")
    assert r.returncode == 2
    assert r.stderr.strip() == (f"interact: error: --record {blocker / 'x.mcap'}: cannot "
                                f"write: {blocker} is a file, not a directory")


@pytest.mark.parametrize("fails_at", [0, 3], ids=["first sample, before any tick",
                                                  "mid-session"])
def test_a_full_disk_under_out_ends_the_session_with_gc_on_and_the_recording_closed(
        tmp_path, cfg, monkeypatch, fails_at):
    """``--out`` cannot be written (ENOSPC), also on its first row, which the loop writes
    before its first tick: one line naming --out, no partial CSV, the recording still closed
    whole (with the error), and Python's automatic GC on again after the paced loop."""
    import errno
    import gc

    from sim.trajectory import TrajectoryWriter

    real, calls = TrajectoryWriter.write, [0]

    def write(self, *args, **kw):
        calls[0] += 1
        if calls[0] > fails_at:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, *args, **kw)

    monkeypatch.setattr(TrajectoryWriter, "write", write)
    out, rec = tmp_path / "traj.csv", tmp_path / "s.mcap"
    opts = SessionOptions(sim=cfg, clock="sim", speed=1.0, duration=0.3, record=str(rec),
                          trajectory_out=str(out), trajectory_rate_hz=50)
    result = Session(opts).run()
    assert result.error == f"--out {out}: cannot write: No space left on device; nothing " \
                           "was written there"
    assert result.stop_reason == "error" and gc.isenabled()
    assert not out.exists() and list(tmp_path.iterdir()) == [rec]
    got = read_recording(rec)
    assert not got.truncated
    assert [e["message"] for e in got.topic("/session/events") if e["kind"] == "error"] == \
        [result.error]
