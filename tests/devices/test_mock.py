"""Mock devices: deterministic on a simulated clock, the paper's 54 conditions, geometry."""

import math
import time

import numpy as np
import pytest

import devices
from common.impacts import ImpactPresets, read_impact_presets
from devices.mock import FIGURE9_CONDITIONS, impact_force


def _run(url, steps, dt=0.01):
    clk = devices.SimClock()
    out = []
    with devices.open(url, clock=clk) as dev:
        for _ in range(steps):
            clk.advance(dt)
            out += dev.poll()
    return out, dev


def _key(samples):
    return [(s.t_arrival_ns, s.valid, tuple(s.force), tuple(s.torque),
             tuple(sorted(s.extras.items()))) for s in samples]


@pytest.mark.parametrize("url", [
    "mock://random-impacts?seed=11&interval=0.2&start=0.05",
    "mock://sine?freq=3&noise=0.5&seed=4",
    "mock://constant?force=1,2,3&noise=0.1&seed=2",
    "mock://impacts?t=0.1&repeat=0.3&count=3&shape=halfsine",
])
def test_deterministic_for_a_seed_and_independent_of_polling(url):
    a, _ = _run(url, 100)
    b, _ = _run(url, 100)
    c, _ = _run(url, 25, dt=0.04)  # same 1 s, polled differently
    assert _key(a) == _key(b) == _key(c)
    assert len(a) == 1001  # rate 1000 Hz, t = 0 .. 1 s inclusive


def test_seeds_differ():
    a, _ = _run("mock://random-impacts?seed=1&interval=0.1&start=0", 100)
    b, _ = _run("mock://random-impacts?seed=2&interval=0.1&start=0", 100)
    assert _key(a) != _key(b)


def test_random_impacts_draw_exactly_the_54_conditions():
    assert len(FIGURE9_CONDITIONS) == 54 == len(set(FIGURE9_CONDITIONS))
    presets = read_impact_presets()
    samples, dev = _run("mock://random-impacts?seed=5&interval=0.2&start=0.1&count=108&rate=200",
                        2300)
    drawn = [(i.pos_deg, i.dir_deg, i.h, i.strength) for i in dev.impacts]
    assert len(drawn) == 108
    assert sorted(drawn[:54]) == sorted(FIGURE9_CONDITIONS)  # each once per block of 54
    assert sorted(drawn[54:]) == sorted(FIGURE9_CONDITIONS)
    assert drawn[:54] != drawn[54:]
    on = [s for s in samples if s.extras]
    assert {s.extras["impact"] for s in on} == set(range(108))
    for s in on:
        e = s.extras
        assert e["pos_deg"] in (-45, 0, 45) and e["dir_deg"] in (-45, 0, 45)
        assert e["h"] in (0.0, 0.5, 1.0) and e["strength"] in ("weak", "strong")
        assert e["magnitude"] == presets.magnitude(e["strength"])
        assert np.allclose(s.force, impact_force(e["magnitude"], e["pos_deg"], e["dir_deg"]))
    # uniform draws stay inside the grid too
    _, dev = _run("mock://random-impacts?seed=5&interval=0.1&start=0&draw=uniform&count=60",
                  700)
    assert {(i.pos_deg, i.dir_deg, i.h, i.strength) for i in dev.impacts} <= set(
        FIGURE9_CONDITIONS)


def test_impact_geometry_and_timing():
    # pos = dir = 0 pushes the chest straight back (-z); pos + dir = 90 pushes toward -x
    assert np.allclose(impact_force(100, 0, 0), [0, 0, -100])
    assert np.allclose(impact_force(100, 45, 45), [-100, 0, 0])
    samples, _ = _run("mock://impacts?t=0.5&magnitude=250&pos_deg=-45&dir_deg=0&h=0.5"
                      "&duration=0.05", 100)
    on = [s for s in samples if s.extras]
    assert len(on) == 50 and on[0].t_device == pytest.approx(0.5)
    assert np.allclose(on[0].force, [250 * math.sin(math.radians(45)), 0,
                                     -250 * math.cos(math.radians(45))])
    assert on[0].extras == {"impact": 0, "h": 0.5, "pos_deg": -45.0, "dir_deg": 0.0,
                            "magnitude": 250.0, "duration": 0.05}
    assert all(np.all(s.force == 0) for s in samples if not s.extras)


def test_presets_from_paper_toml_and_impact_file(tmp_path):
    cfg = tmp_path / "paper.toml"
    cfg.write_text("[impacts]\nweak = 40.0\nstrong = 400.0\nduration = 0.2\n")
    assert read_impact_presets(cfg) == ImpactPresets(weak=40.0, strong=400.0, duration=0.2)
    script = tmp_path / "push.toml"
    script.write_text("[[impact]]\nt = 0.2\nmagnitude = 'weak'\nh = 1.0\n"
                      "[[impact]]\nt = 0.5\nforce = [0.0, 0.0, -50.0]\nduration = 0.01\n")
    samples, dev = _run(f"mock://impacts?file={script}", 100)
    assert [i.t for i in dev.impacts] == [0.2, 0.5]
    assert dev.impacts[0].magnitude == read_impact_presets().weak
    assert sum(1 for s in samples if s.extras.get("impact") == 1) == 10


def test_mock_handle_follows_its_trajectory_and_echoes_force():
    clk = devices.SimClock()
    with devices.open("mock://handle?radius=0.05&freq=1&press_start=0.2&press_end=0.3",
                      clock=clk) as dev:
        assert dev.info.spec.max_force == 10.0 and dev.info.spec.workspace_radius == 0.08
        clk.advance(0.25)
        first = dev.poll()
        dev.set_force([0.0, 0.0, 50.0])  # clamped to 10 N
        clk.advance(0.25)
        second = dev.poll()
    s = first[-1]
    assert isinstance(s, devices.HandleSample) and s.buttons == 1
    assert np.allclose(s.position, [0.05 * math.cos(2 * math.pi * 0.25),
                                    0.05 * math.sin(2 * math.pi * 0.25), 0])
    assert np.allclose(s.velocity, [-0.05 * 2 * math.pi, 0, 0], atol=1e-9)
    assert np.allclose(second[-1].force_command, [0, 0, 10.0]) and second[-1].buttons == 0


def test_wall_clock_mock_streams_in_its_thread():
    with devices.open("mock://sine?rate=500") as dev:
        time.sleep(0.2)
        got = dev.poll()
    # made by its thread while nobody polled: on the grid, without a gap
    dt = np.diff([s.t_arrival_ns for s in got])
    assert len(got) > 1 and np.all(dt == 2_000_000)


def test_queue_bounded_drops_counted():
    clk = devices.SimClock()
    with devices.open("mock://constant?queue=100", clock=clk) as dev:
        clk.advance(1.0)
        got = dev.poll()
    assert len(got) == 100 and dev.counters.dropped == 901
    assert got[-1].t_device == pytest.approx(1.0)  # the newest are kept
