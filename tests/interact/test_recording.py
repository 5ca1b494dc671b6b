"""Recordings: channels with schemas, clean closes on SIGINT/SIGTERM/SIGHUP, little lost on SIGKILL,
and the export / plot commands that make a session readable."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from interact.channels import channel_of
from interact.recorder import read_recording
from interact.replay import plan_from_mcap
from tests.interact.channel_checks import schemas_in_file, validate_recording

TOPICS = {"/devices/0/samples", "/forces/applied", "/forces/feedback", "/characters/state",
          "/session/events", "/session/loop", "/foxglove/transforms", "/foxglove/scene",
          "/characters/plot"}


def _live(repo, rec, *extra: str) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    return subprocess.Popen(
        [sys.executable, "-m", "interact", "run", "--headless", "--quiet", "--duration", "30",
         "--device", "mock://impacts?t=0.5&repeat=0.5&count=0&magnitude=weak", "--record",
         str(rec), *extra], cwd=repo, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)


def _wait_recording(rec, seconds: float) -> None:
    """Until the file has data and the session has run about ``seconds``."""
    deadline = time.monotonic() + 30
    while not (rec.exists() and rec.stat().st_size > 2000):
        assert time.monotonic() < deadline, "the session never started recording"
        time.sleep(0.05)
    time.sleep(seconds)


def test_the_chunk_is_closed_every_flush_ms_on_the_recorders_clock(tmp_path, monkeypatch):
    """What SIGKILL can lose is bounded by the flush: the chunk is closed and the file
    flushed at least every ``flush_ms`` + ``batch_ms`` of the recorder's clock (here a clock
    the test moves 1 ms a tick, so the bound holds however loaded the machine is), and
    every message written reads back."""
    from interact import recorder as recorder_mod
    from interact.recorder import BATCH_MS, Recorder

    now = [100.0]
    monkeypatch.setattr(recorder_mod.time, "perf_counter", lambda: now[0])
    rec = Recorder.open(tmp_path / "open.mcap", {"format": "interact-session/2"}, [], 0)
    flushes: list[float] = []
    real_flush = rec._writer.flush

    def spy() -> None:
        flushes.append(now[0])
        real_flush()

    rec._writer.flush = spy
    for k in range(300):  # 300 ms of 1 kHz ticks
        rec.write("/session/events", k * 1_000_000, {
            "t": k * 1e-3, "tick": k, "kind": "command", "device": None, "message": "x"})
        now[0] += 1e-3
        rec.maybe_flush()
    rec.close()
    gaps = [b - a for a, b in zip([100.0, *flushes], flushes, strict=False)]
    assert len(flushes) >= 5 and max(gaps) <= (rec.flush_ms + BATCH_MS) * 1e-3 + 1e-9
    got = read_recording(tmp_path / "open.mcap").topic("/session/events")
    assert [m["tick"] for m in got] == list(range(300))


def test_sigkill_leaves_a_readable_replayable_recording(tmp_path, repo):
    """SIGKILL mid-recording leaves a file cut short that reads back up to its last flushed
    chunk (how much that can be is the flush's bound, above) and replays."""
    rec = tmp_path / "killed.mcap"
    p = _live(repo, rec)
    _wait_recording(rec, 1.5)
    killed_at = time.time_ns()
    p.send_signal(signal.SIGKILL)
    p.wait(10)
    r = read_recording(rec)
    assert r.truncated and "interact.end" not in r.metadata and not r.damage
    assert r.end_log_ns < killed_at  # nothing from after the kill
    state = r.topic("/characters/state")
    assert state and r.topic("/devices/0/samples")
    assert validate_recording(rec)["/session/loop"] >= 1  # a wall-clock session's channels
    # a cut-short recording still replays, up to its last tick
    plan = plan_from_mcap(rec)
    assert plan.ticks >= state[-1]["tick"] + 1


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP])
def test_sigterm_and_sigint_close_the_recording_cleanly(tmp_path, repo, sig):
    rec = tmp_path / "stopped.mcap"
    p = _live(repo, rec)
    _wait_recording(rec, 0.7)
    p.send_signal(sig)
    _, err = p.communicate(timeout=20)
    assert p.returncode == 0, err
    r = read_recording(rec)
    assert not r.truncated
    end = r.metadata["interact.end"]
    assert end["stop_reason"] == sig.name and int(end["ticks"]) > 0
    last = r.topic("/session/events")[-1]
    assert last["kind"] == "stopped" and last["message"] == sig.name


def test_channels_schemas_and_metadata(tmp_path, cli, repo):
    """Every message of every channel fits the schema its channel module owns, and the file
    carries exactly those schemas."""
    rec = tmp_path / "s.mcap"
    r = cli("run", "--headless", "--sim-clock", "--duration", "1.2", "--quiet", "--record",
            rec, "--device", "mock://impacts?t=0.5&magnitude=strong#h=1.0",
            "--device", "mock://handle")
    assert r.returncode == 0, r.stderr
    counts = validate_recording(rec)
    assert set(counts) >= TOPICS - {"/session/loop"}  # once per wall second: maybe none
    assert counts["/forces/feedback"] == 1200 and counts["/devices/0/samples"] == 1200
    for topic, schema in schemas_in_file(rec).items():
        assert schema == channel_of(topic).schema, topic
    from mcap.reader import make_reader

    with rec.open("rb") as f:
        channels = {c.topic: c for c in make_reader(f).get_summary().channels.values()}
    assert set(channels) == TOPICS | {"/devices/1/samples"}
    assert channels["/devices/0/samples"].metadata["device"].startswith("mock://impacts")
    meta = read_recording(rec).session
    assert meta["config_toml"] == (repo / "configs" / "paper.toml").read_text()
    assert json.loads(meta["versions"])["mujoco"]
    dev = json.loads(meta["devices"])[0]
    assert dev["route"] == {"character": 0, "h": 1.0, "pos_deg": 0.0, "hold_s": 0.25,
                            "torque": False, "frame": "world"}
    sample = read_recording(rec).topic("/devices/0/samples")[550]
    assert {"t", "t_arrival_ns", "t_device", "tick", "t_loop", "valid", "force"} <= set(sample)
    assert sample["extras"]["impact"] == 0


def test_export_and_plot(tmp_path, cli):
    rec = tmp_path / "s.mcap"
    r = cli("run", "--headless", "--sim-clock", "--duration", "3", "--quiet", "--record", rec,
            "--characters", "2", "--device", "mock://impacts?t=0.5&magnitude=strong#character=1")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "csv"
    r = cli("export", rec, "--csv", out)
    assert r.returncode == 0, r.stderr
    files = {p.name for p in out.iterdir()}
    foxglove = {"foxglove_transforms.csv", "foxglove_scene.csv", "characters_plot.csv"}
    assert {"devices_0_samples.csv", "forces_applied.csv", "characters_state.csv",
            "session_events.csv"} | foxglove <= files <= {
        "devices_0_samples.csv", "forces_applied.csv", "characters_state.csv",
        "session_events.csv", "session_loop.csv"} | foxglove  # loop: once per wall second
    with (out / "characters_state.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 300  # one row per character per state sample
    assert {"tick", "character.id", "character.r.x", "character.theta.z",
            "character.quat.w", "character.state"} <= set(rows[0])
    with (out / "forces_applied.csv").open() as f:
        pushed = [r for r in csv.DictReader(f) if r.get("character.id") == "1"]
    assert len(pushed) == 100 and float(pushed[0]["character.force.z"]) < -500
    png = tmp_path / "s.png"
    r = cli("plot", rec, "--out", png)
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    # a trajectory CSV plots too
    traj = tmp_path / "t.csv"
    assert cli("replay", rec, "--as-fast-as-possible", "--out", traj, "--quiet").returncode == 0
    r = cli("plot", traj)
    assert r.returncode == 0 and (tmp_path / "t.png").stat().st_size > 20_000
    r = cli("plot", tmp_path / "nothing.mcap")
    assert r.returncode == 2 and "no such file" in r.stderr
