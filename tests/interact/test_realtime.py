"""Issue 13, the loop in real time: impulses survive stalled and dropped ticks, a device's
backlog is consumed in one tick, and a stalled session replays bit for bit. The stalls are a
test hook (a sleep in the tick, through ``Session(on_tick=...)``), not the machine's load:
these tests assert what the loop does with a late tick, never how fast it is."""

from __future__ import annotations

import json
import time

import numpy as np

from interact.channels import applied, samples
from interact.rate import RATES, TickCost, advice, auto_rate, measure_tick_cost
from interact.recorder import read_recording
from interact.replay import plan_from_mcap
from interact.session import Session
from interact.session_config import DeviceEntry, SessionOptions
from tests.interact.channel_checks import rerecorded

PUSH = "mock://impacts?t=0.3&magnitude=200&duration=0.2"  # 40 N s on the chest


def _stalled(fraction: float, sleep_s: float, seed: int = 0):
    """An ``on_tick`` hook that sleeps ``sleep_s`` in a seeded ``fraction`` of the ticks."""
    rng = np.random.default_rng(seed)
    return lambda session: time.sleep(sleep_s) if rng.random() < fraction else None


def _device_impulse(rec) -> float:
    """|impulse| the device gave: each valid sample's force for its own duration (until
    the next sample)."""
    rows = rec.topic(samples.CHANNEL.topic_of(0))
    t = np.array([s["t_arrival_ns"] for s in rows if s["valid"]], np.int64)
    f = np.array([np.linalg.norm(s["force"]) for s in rows if s["valid"]])
    return float((f[:-1] * np.diff(t) * 1e-9).sum())


def _applied(rec) -> tuple[np.ndarray, list[int]]:
    """The impulse the world received (sum over ticks) and the ticks anything acted in."""
    msgs = rec.topic(applied.CHANNEL.topic)
    total = np.zeros(3)
    for m in msgs:
        for r in m["routes"]:
            total += r["impulse"]
    return total, [m["tick"] for m in msgs if m["routes"]]


def test_impulse_is_conserved_when_30_percent_of_ticks_stall(tmp_path, cfg):
    rec_path = tmp_path / "stalled.mcap"
    opts = SessionOptions(sim=cfg, devices=[DeviceEntry(PUSH)], clock="wall", duration=0.9,
                          record=str(rec_path))
    result = Session(opts, on_tick=_stalled(0.3, 0.004)).run()
    assert result.loop["dropped"] > 0  # the hook made the loop drop ticks
    rec = read_recording(rec_path)
    device = _device_impulse(rec)
    assert abs(device - 40.0) < 0.5  # 200 samples of 200 N at 1 kHz
    world, ticks = _applied(rec)
    assert len(ticks) < 200  # fewer ticks than samples carried the push
    assert abs(np.linalg.norm(world) - device) <= 0.01 * device
    # and the world moved with it: the replay of this stalled session is bit-identical
    a, b = rec, rerecorded(rec_path, tmp_path / "again.mcap")
    for topic in ("/characters/state", "/forces/applied"):  # t: the live loop's wall time
        assert [{**m, "t": 0} for m in a.topic(topic)] == \
            [{**m, "t": 0} for m in b.topic(topic)], topic


def test_a_backlog_after_a_50_ms_stall_is_consumed_in_one_tick(tmp_path, cfg):
    """The tick after a 50 ms stall takes the ~50 samples that queued and its step carries
    all of their impulse; none waits for a later tick."""
    rec_path = tmp_path / "stall.mcap"
    stall_at = 400

    def hook(session):
        if session.tick == stall_at:
            time.sleep(0.05)

    opts = SessionOptions(sim=cfg, devices=[DeviceEntry("mock://constant?force=0,0,-20")],
                          clock="wall", duration=0.7, record=str(rec_path))
    Session(opts, on_tick=hook).run()
    rec = read_recording(rec_path)
    rows = rec.topic(samples.CHANNEL.topic_of(0))
    per_tick = np.bincount([s["tick"] for s in rows])
    assert per_tick[stall_at] >= 45  # the backlog, all in the tick after the stall
    t_tick = next(s["t_loop"] for s in rows if s["tick"] == stall_at)
    left = [s for s in rows if s["tick"] > stall_at and s["t"] < t_tick - 0.002]
    assert not left  # nothing that had come by then waited for a later tick
    after = [m for m in rec.topic(applied.CHANNEL.topic) if m["tick"] == stall_at]
    impulse = after[0]["routes"][0]["impulse"][2]
    mine = [s for s in rows if s["tick"] == stall_at]
    span = (mine[-1]["t_arrival_ns"] - mine[0]["t_arrival_ns"]) * 1e-9
    # the backlog's impulse (~1 N s, fifty ticks' worth) in one step, give or take the held
    # force that catch-up ticks before had applied ahead of the samples' arrival stamps (at
    # most max_catchup = 10 ticks of it)
    assert abs(impulse + 20 * span) < 20 * 0.012


def test_rate_auto_picks_a_lower_rate_when_the_tick_is_inflated(cfg):
    """The start-up probe runs the session's own tick; a hook that makes every tick cost
    1.3 ms more leaves 1 kHz and 500 Hz out of reach (their periods' headroom), so auto
    takes 250 Hz, and the requested 1 kHz gets its one-line warning."""
    cost = measure_tick_cost(cfg, 1, ticks=40, on_tick=lambda s: time.sleep(0.0013))
    assert cost.p99_us >= 1300 and 0 < cost.mj_step_us < cost.p50_us
    assert auto_rate(cost) == 250.0
    line = advice(cost, 1000.0)
    assert line.startswith("this machine cannot hold 1000 Hz: a tick costs")
    assert auto_rate(TickCost(100.0, 200.0, 5.0)) == 1000.0
    assert auto_rate(TickCost(500.0, 900.0, 5.0)) == 500.0
    assert "--rate auto would pick 500 Hz" in advice(TickCost(500.0, 900.0, 5.0), 1000.0)
    assert advice(TickCost(100.0, 200.0, 5.0), 1000.0) is None


def test_a_live_session_says_when_its_rate_is_not_held(cfg):
    """At a fixed rate the session measures its own first second of ticks: inflated by the
    hook past 1 kHz, it says so once, in one line that offers --rate auto."""
    said = []
    opts = SessionOptions(sim=cfg, clock="wall", duration=2.2)
    Session(opts, on_tick=lambda s: time.sleep(0.0013), on_advice=said.append).run()
    assert len(said) == 1 and said[0].startswith("this machine cannot hold 1000 Hz")
    assert "--rate auto would pick 250 Hz" in said[0] or "even 250 Hz" in said[0]


def test_rate_auto_is_recorded_and_replayed_at(tmp_path, cli):
    rec_path = tmp_path / "auto.mcap"
    r = cli("run", "--headless", "--rate", "auto", "--duration", "1.5", "--record", rec_path,
            "--device", "mock://constant?force=0,0,-5")
    assert r.returncode == 0, r.stderr
    assert "--rate auto:" in r.stderr and " Hz" in r.stderr
    meta = read_recording(rec_path).session
    rate = json.loads(meta["rate"])
    assert rate["asked"] == "auto" and rate["rate_hz"] in RATES
    assert float(meta["dt"]) == 1.0 / rate["rate_hz"]
    assert rate["tick_cost"]["p99_us"] > 0
    assert plan_from_mcap(rec_path).cfg.world.dt == float(meta["dt"])
    assert f"of {rate['rate_hz']:.0f} Hz" in r.stderr  # the status line: achieved of asked


def test_the_loops_first_full_collection_is_done_before_its_clock_starts(tmp_path, cfg):
    """The paced loop collects and freezes everything once as it begins (tens of ms in a
    big process): before tick 0's due time is set, or the first ticks start that late and
    are dropped."""
    import gc

    ends: list[int] = []

    def on_collect(phase: str, info: dict) -> None:
        if phase == "stop" and info["generation"] == 2:
            ends.append(time.perf_counter_ns())

    rec = tmp_path / "t.mcap"
    gc.callbacks.append(on_collect)
    try:
        before = time.perf_counter_ns()
        Session(SessionOptions(sim=cfg, clock="wall", duration=0.05, record=str(rec))).run()
    finally:
        gc.callbacks.remove(on_collect)
    started = next(e for e in read_recording(rec).topic("/session/events")
                   if e["kind"] == "started")
    full = [t for t in ends if t > before]
    assert full and full[0] < int(started["t0_perf_ns"])


def test_the_paced_loop_collects_garbage_in_its_slack_never_inside_a_tick(cfg):
    """Python's collector used to run wherever an allocation tripped it, inside a tick (up
    to 18 ms). In a paced session it is off; the loop runs the collections that fall due
    from the pacer's wait, before it sleeps, and the cycles the ticks leave are still
    freed while the session runs; after it, automatic collection is back on."""
    import gc
    import sys
    import weakref

    freed = [0]
    where: list[str] = []
    seen: dict[str, object] = {}

    class Cycle:
        def __init__(self) -> None:
            self.me = self

    def on_collect(phase: str, info: dict) -> None:
        if phase == "start" and seen.get("running"):
            names, f = set(), sys._getframe(1)
            while f is not None:
                names.add(f.f_code.co_qualname)
                f = f.f_back
            # "other": an automatic collection (the collector on) before the loop's first
            # tick or as the session closes after its last, never one run while it is off
            where.append("wait" if "Pacer.wait" in names else
                         "tick" if "Session._tick" in names else
                         "other" if gc.isenabled() else "other, while off")

    def hook(session) -> None:
        seen["running"] = True
        seen["enabled"] = seen.get("enabled", False) or gc.isenabled()
        for _ in range(20):  # garbage only the cyclic collector can free
            weakref.finalize(Cycle(), lambda: freed.__setitem__(0, freed[0] + 1))
        seen["freed_while_running"] = freed[0]

    gc.callbacks.append(on_collect)
    try:
        opts = SessionOptions(sim=cfg, clock="sim", speed=1.0, duration=0.6)
        Session(opts, on_tick=hook).run()
        seen["running"] = False
    finally:
        gc.callbacks.remove(on_collect)
    assert not seen["enabled"] and gc.isenabled()
    assert "wait" in where and set(where) <= {"wait", "other"}, where
    assert seen["freed_while_running"] > 0
