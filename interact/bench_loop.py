"""``interact bench loop``: how well the real-time loop keeps time, idle and while rendering.

Both runs are the architecture of ``interact run`` with a window: the session (one
character, a Bota serial sensor read through its emulator on a pseudo-terminal) in a child
process, recorded to a temporary MCAP file; this process writes probe frames to the
emulator's pty and, in the ``rendering`` run, renders the session's snapshots at up to 60
frames/s at 1280x720 with render.offscreen (EGL; llvmpipe on this machine), the same scene the
window draws.

Device-to-world latency: every 10 ms this process writes one Bota frame whose Fx, Fy carry a
probe number and notes ``perf_counter_ns`` just before the write; the recording says at which tick
the sample carrying that number was consumed and applied (its start time, on the same
monotonic clock via the session's ``t0_perf_ns``). Latency = tick start − write time; the
loop's share of it is the tick start − the sample's arrival stamp (the reader thread's).

The table (not ``--json``) adds the machine's timer floor: the same pacing with no work.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

PROBE_PERIOD_S = 0.01
PROBE_BASE = 100.0  # probe k: Fx = 100 + k % 1000, Fy = k // 1000 (the emulator's own
# signal stays below 20 N, and every probe within the sensor's default 2000 N range)
RENDER_FPS = 60.0
RENDER_SIZE = (1280, 720)


def _session_opts(url: str, seconds: float, record: str) -> Any:
    from interact.session_config import DeviceEntry, SessionOptions
    from sim.config import load_sim_config

    return SessionOptions(sim=load_sim_config(), devices=[DeviceEntry(url)], clock="wall",
                          duration=seconds, record=record, source="bench loop")


class _Renderer:
    """The window's scene, drawn headless from the session's snapshots."""

    def __init__(self) -> None:
        from render.camera import Camera
        from render.offscreen import Offscreen
        from render.snapshot import SceneBuilder

        self.off = Offscreen(RENDER_SIZE, samples=0)  # as the window
        self.camera = Camera()
        self.builder = SceneBuilder()
        self.frames = 0
        self.label = f"render.offscreen {RENDER_SIZE[0]}x{RENDER_SIZE[1]} ({self.off.gl_renderer})"

    def frame(self, snap: Any) -> None:
        from interact.frontend import render_snapshot

        scene = self.builder.build(render_snapshot(snap))
        self.off.render(scene, self.camera)
        self.frames += 1

    def close(self) -> None:
        self.off.release()


def measure(seconds: float, render: bool) -> dict[str, Any]:
    """One run: the loop's figures and the probe latencies (plus extras for the table)."""
    from devices.emulators.bota import BotaEmulator, encode_frame
    from interact.process import SessionProcess
    from interact.recorder import read_recording

    tmp = tempfile.mkdtemp(prefix="interact-bench-loop-")
    record = str(Path(tmp) / "bench.mcap")
    renderer = _Renderer() if render else None
    writes: dict[int, int] = {}
    # sinc=65535: the emulator's own stream is < 1 Hz, the probes are what the loop reads
    with BotaEmulator(rate_hz=1.0) as emu:
        proc = SessionProcess(_session_opts(f"bota://{emu.port}?sinc=65535", seconds, record))
        try:
            proc.start()
            t_end = time.perf_counter() + seconds - 0.2
            next_probe = next_frame = time.perf_counter()
            k = 0
            while time.perf_counter() < t_end and proc.running:
                now = time.perf_counter()
                if now >= next_probe:
                    frame = encode_frame((PROBE_BASE + k % 1000, k // 1000, 0.0, 0.0, 0.0,
                                          0.0))
                    writes[k] = time.perf_counter_ns()
                    emu.write_raw(frame)
                    k += 1
                    next_probe += PROBE_PERIOD_S
                if renderer is not None and now >= next_frame:
                    snap = proc.snapshot()
                    if snap is not None:
                        renderer.frame(snap)
                    next_frame = max(next_frame + 1.0 / RENDER_FPS, time.perf_counter())
                wait = min(next_probe, next_frame if renderer else next_probe)
                wait -= time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
            result = proc.wait(timeout=seconds + 30)
        finally:
            proc.stop()
            proc.close()
            if renderer is not None:
                renderer.close()
    if result is None:
        raise RuntimeError(f"the session did not finish: {proc.error}")
    from interact.channels import events, samples

    rec = read_recording(record)
    started = next(e for e in rec.topic(events.CHANNEL.topic) if e["kind"] == "started")
    t0 = int(started["t0_perf_ns"])
    lat, queued = [], []
    for s in rec.topic(samples.CHANNEL.topic_of(0)):
        fx, fy = s["force"][0], s["force"][1]
        if s["valid"] and fx >= PROBE_BASE:
            probe = round(fx - PROBE_BASE) + 1000 * round(fy)
            if probe in writes:
                lat.append((t0 + round(s["t_loop"] * 1e9) - writes[probe]) / 1e3)
                queued.append((round(s["t_loop"] * 1e9) - s["t_arrival_ns"]) / 1e3)
    Path(record).unlink(missing_ok=True)
    Path(tmp).rmdir()
    lp = result.loop
    lat_a = np.array(lat) if lat else np.zeros(1)
    queued_a = np.array(queued) if queued else np.zeros(1)
    out = {
        "period_us": lp["period_us"],
        "lateness_us": {"p99": lp["lateness_us"]["p99"]},
        "overruns": lp["overruns"],
        "dropped": lp["dropped"],
        "device_latency_us": {"p50": round(float(np.percentile(lat_a, 50)), 1),
                              "p99": round(float(np.percentile(lat_a, 99)), 1)},
        # the loop's share of it: from the sample's arrival (the reader thread's stamp) to
        # the start of the tick that applied it
        "arrival_to_tick_us": {"p50": round(float(np.percentile(queued_a, 50)), 1),
                               "p99": round(float(np.percentile(queued_a, 99)), 1)},
        # the tick's own work, beside the bare mj_step timed inside the same ticks, and
        # their ratio percentile by percentile: work p50 / mj_step p50, work p99 / mj_step p99
        "tick_work_us": {k: lp["tick_work_us"][k] for k in ("p50", "p99", "max")},
        "mujoco_step_us": {k: lp["mujoco_step_us"][k] for k in ("p50", "p99")},
    }
    w, m = out["tick_work_us"], out["mujoco_step_us"]
    out["work_per_mj_step"] = {k: round(w[k] / m[k], 1) if m[k] > 0 else 0.0
                               for k in ("p50", "p99")}
    extra = {"probes": len(writes), "matched": len(lat), "dropped": lp["dropped"],
             "ticks": lp["ticks"], "scheduling": started.get("scheduling", "?"),
             "render": renderer.label if renderer else "none",
             "fps": round(renderer.frames / seconds, 1) if renderer else 0.0}
    return {"figures": out, "extra": extra}


def timer_floor(seconds: float) -> dict[str, float]:
    """The machine's own floor: the same sleep-then-spin pacing (and SCHED_FIFO, timer
    slack) with no work at all. Lateness here is what the OS and other programs impose."""
    from interact.loop import LoopStats, Pacer, Realtime

    with Realtime(fifo=True) as rt:
        pacer = Pacer(1_000_000)
        stats = LoopStats(1_000_000)
        pacer.start()
        for _ in range(int(seconds * 1000)):
            stats.record(pacer.wait())
    lp = stats.summary()
    return {"lateness_p99": lp["lateness_us"]["p99"], "max": lp["lateness_us"]["max"],
            "overruns": lp["overruns"], "seconds": seconds, "scheduling": rt.got}


def run(args: argparse.Namespace) -> dict:
    idle = measure(args.seconds, render=False)
    rendering = measure(args.seconds, render=True)
    result = {"idle": idle["figures"], "rendering": rendering["figures"]}
    if not getattr(args, "json", False):  # the table also shows the machine's timer floor
        result["_extra"] = {"idle": idle["extra"], "rendering": rendering["extra"],
                            "seconds": args.seconds,
                            "floor": timer_floor(min(args.seconds, 10.0))}
    return result


def format_table(result: dict) -> str:
    extra = result.get("_extra", {})
    lines = [f"{'':10} {'period p50':>11} {'p99':>8} {'max':>8} {'late p99':>9} "
             f"{'overruns>1ms':>13} {'dev lat p50':>12} {'p99':>8} {'work p50':>9} "
             f"{'p99':>7} {'mj_step p50':>12} {'p99':>6}   (us)"]
    for name in ("idle", "rendering"):
        r = result[name]
        w, m = r["tick_work_us"], r["mujoco_step_us"]
        lines.append(f"{name:10} {r['period_us']['p50']:>11.1f} {r['period_us']['p99']:>8.1f} "
                     f"{r['period_us']['max']:>8.1f} {r['lateness_us']['p99']:>9.1f} "
                     f"{r['overruns']:>13d} {r['device_latency_us']['p50']:>12.1f} "
                     f"{r['device_latency_us']['p99']:>8.1f} {w['p50']:>9.1f} {w['p99']:>7.1f} "
                     f"{m['p50']:>12.1f} {m['p99']:>6.1f}")
    for name in ("idle", "rendering"):
        r = result[name]
        w, m, q = r["tick_work_us"], r["mujoco_step_us"], r["arrival_to_tick_us"]
        lines.append(f"{name}: device -> world of which arrival -> tick (the loop's share) "
                     f"p50 {q['p50']:.0f} us, p99 {q['p99']:.0f} us")
        x = r["work_per_mj_step"]
        lines.append(f"{name}: tick work p50 {x['p50']:.1f}x the bare mj_step p50, p99 "
                     f"{x['p99']:.1f}x the mj_step p99, of the same ticks (target 5x, 15x); "
                     f"work max {w['max']:.0f} us")
    for name in ("idle", "rendering"):
        e = extra.get(name)
        if e:
            lines.append(f"{name}: {e['ticks']} ticks in {extra['seconds']:g} s, "
                         f"{e['dropped']} dropped, {e['matched']}/{e['probes']} probes "
                         f"matched, scheduling {e['scheduling']}, render load: {e['render']}"
                         + (f" at {e['fps']:.1f} frames/s" if e["fps"] else ""))
    f = extra.get("floor")
    if f:
        lines.append(f"timer floor (no work, {f['scheduling']}, {f['seconds']:g} s): lateness "
                     f"p99 {f['lateness_p99']:.1f} us, max {f['max']:.0f} us, "
                     f"{f['overruns']} ticks over 1 ms late: what this machine imposes")
    return "\n".join(lines)
