"""What looks at a running session: the window (under Xvfb), a live video, the benchmark."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest

from interact.frontend import IMPACTS_URL
from interact.recorder import read_recording


def test_run_opens_the_window_when_a_display_exists(tmp_path, repo):
    """With a display and no --headless, `interact run` draws the session in the renderer's
    window (this process) while the loop runs in its own; the window's devices are added:
    the mouse, and the impacts key's random impacts (closed until the key)."""
    xvfb_run = shutil.which("xvfb-run")
    if xvfb_run is None:
        pytest.skip("no xvfb-run (./dev.sh installs xvfb)")
    rec = tmp_path / "window.mcap"
    r = subprocess.run([xvfb_run, "-a", "-s", "-screen 0 800x600x24", sys.executable, "-m",
                        "interact", "run", "--duration", "2.5", "--record", str(rec),
                        "--device", "mock://impacts?t=0.5&magnitude=strong"],
                       cwd=repo, capture_output=True, text=True, timeout=90)
    assert r.returncode == 0, r.stderr
    assert "stopped: duration" in r.stdout
    got = read_recording(rec)
    devices = json.loads(got.session["devices"])
    assert [d["url"] for d in devices] == ["mock://impacts?t=0.5&magnitude=strong",
                                           "mouse://default", IMPACTS_URL]
    assert devices[2]["armed_by"] == "impacts" and not got.topic("/devices/2/samples")
    # the 100 ms impact acted on every tick of its 100 due ticks that ran; a loaded machine
    # drops ticks (counted), it does not lose the push
    applied = got.topic("/forces/applied")
    dropped = json.loads(got.metadata["interact.end"]["loop"])["dropped"]
    assert applied and len(applied) + dropped >= 99
    ticks = [m["tick"] for m in applied]  # one push, on consecutive ticks
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks)))


def test_run_headless_video(tmp_path, cli):
    from render.offscreen import probe_video

    out = tmp_path / "live.mp4"
    r = cli("run", "--headless", "--video", out, "--duration", "1.5", "--quiet",
            "--device", "mock://impacts?t=0.5&magnitude=strong")
    assert r.returncode == 0, r.stderr
    info = probe_video(out)
    assert 20 <= info["frames"] <= 92 and info["size"] == (1280, 720)  # as drawing keeps up


def test_bench_loop_json(repo):
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    r = subprocess.run([sys.executable, "-m", "interact", "bench", "loop", "--seconds", "1",
                        "--json"], cwd=repo, capture_output=True, text=True, timeout=120,
                       env=env)
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert set(result) == {"idle", "rendering"}
    for run in result.values():
        assert set(run) == {"period_us", "lateness_us", "overruns", "dropped",
                            "device_latency_us", "arrival_to_tick_us", "tick_work_us",
                            "mujoco_step_us", "work_per_mj_step"}
        assert 0 < run["mujoco_step_us"]["p50"] <= run["tick_work_us"]["p50"]
        w, m, x = run["tick_work_us"], run["mujoco_step_us"], run["work_per_mj_step"]
        assert w["p50"] <= w["p99"] <= w["max"]
        assert x == {k: round(w[k] / m[k], 1) for k in ("p50", "p99")}  # each its own
        assert set(run["period_us"]) == {"p50", "p99", "max"}
        assert set(run["lateness_us"]) == {"p99"}
        assert set(run["device_latency_us"]) == {"p50", "p99"}
        # the figures are the machine's (the README reports them beside their baseline);
        # what holds anywhere is that they are measured and ordered
        p = run["period_us"]
        assert 0 < p["p50"] <= p["p99"] <= p["max"] and run["overruns"] >= 0
        d = run["device_latency_us"]
        assert 0 < d["p50"] <= d["p99"]
