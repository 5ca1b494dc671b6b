"""The router: samples -> world forces, frames, body points, hold, validity, NaN safety."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from common.errors import ConfigError
from devices.samples import ForceSample
from interact.router import Route, Router, split_fragment
from interact.session import Session
from interact.session_config import DeviceEntry, SessionOptions
from sim.impacts import Impact, surface_point
from sim.state import CharacterState
from sim.world import World


class _WorldInputs:
    """Records what the router hands to a world (the world is not under test here)."""

    def __init__(self, n: int) -> None:
        # what the router writes (a world's held_* arrays), under shorter names
        self.force = self.held_force = np.zeros((n, 3))
        self.point = self.held_point = np.zeros((n, 3))
        self.torque = self.held_torque = np.zeros((n, 3))

    def set_external_force(self, ids, force, point):
        assert np.isfinite(force).all() and np.isfinite(point).all()
        self.force[ids], self.point[ids] = force, point

    def set_external_torque(self, ids, torque):
        assert np.isfinite(torque).all()
        self.torque[ids] = torque

    def clear_external_forces(self):
        self.force[:] = 0.0
        self.torque[:] = 0.0


def _state(n: int = 1, heading_deg: float = 0.0, r=(0.0, 0.8, 0.0)) -> CharacterState:
    """Upright characters turned by ``heading_deg`` counter-clockwise about +y."""
    a = math.radians(heading_deg)
    rot = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    quat = np.array([math.cos(a / 2), 0.0, math.sin(a / 2), 0.0])
    z = np.zeros((n, 3))
    return CharacterState(time=0.0, r=np.tile(r, (n, 1)), rdot=z, theta=z, theta_dot=z,
                          quat=np.tile(quat, (n, 1)), rot=np.tile(rot, (n, 1, 1)), omega=z,
                          state=np.zeros(n, np.int64), behavior=np.zeros(n, np.int64))


DT = 0.001
MS = 1_000_000  # ns


def _sample(force, valid=True, t=0, **extras) -> ForceSample:
    s = ForceSample(t_arrival_ns=t, force=np.asarray(force, float), extras=extras)
    if not valid:
        s.invalidate("flagged by device")
    return s


def test_mock_impact_through_the_router_is_the_sims_impact(cfg):
    """An off-axis mock impact routed live gives the trajectory of World.schedule_impact."""
    states = []
    opts = SessionOptions(sim=cfg, clock="sim", speed=None, duration=2.5, devices=[
        DeviceEntry("mock://impacts?t=1&magnitude=strong&h=1.2&pos_deg=-45&dir_deg=45")])
    Session(opts, on_sample=lambda s, a: states.append(s.r.copy())).run()
    w = World(cfg, 1)
    w.schedule_impact(Impact(at=1.0, force=cfg.impacts.strong, duration=cfg.impacts.duration,
                             h=1.2, pos_deg=-45, dir_deg=45))
    ref = [w.state().r.copy()]
    for k in range(2500):
        w.step()
        if (k + 1) % 10 == 0:
            ref.append(w.state().r.copy())
    assert len(states) == len(ref) == 251
    np.testing.assert_allclose(np.array(states), np.array(ref), rtol=0, atol=1e-9)
    assert np.hypot(*(ref[-1][0] - ref[0][0])[[0, 2]]) > 0.3  # the push really moved it


def test_frames_and_body_points(cfg):
    ch = cfg.character
    routes = [Route(point=(0.0, 0.2, 0.1)), Route(character=1, h=1.0, pos_deg=90.0, frame="body"),
              Route(character=2, frame="heading")]
    router = Router(ch, 3, routes, ["world", "world", "world"], DT)
    w = _WorldInputs(3)
    st = _state(3, heading_deg=90.0)  # facing +x
    router.consume(0, [_sample([0, 0, -10])])
    router.consume(1, [_sample([0, 0, -10])])
    router.consume(2, [_sample([0, 0, -10])])  # "backwards" in the heading frame
    router.apply(w, st)
    rot = st.rot[0]
    np.testing.assert_allclose(w.force[0], [0, 0, -10])  # world frame: as given
    np.testing.assert_allclose(w.point[0], st.r[0] + rot @ [0, 0.2, 0.1])
    np.testing.assert_allclose(w.force[1], rot @ [0, 0, -10], atol=1e-12)  # body frame
    p_body = surface_point(ch, 1.0, math.radians(90.0))
    np.testing.assert_allclose(w.point[1], st.r[1] + rot @ p_body)
    np.testing.assert_allclose(w.force[2], [-10, 0, 0], atol=1e-12)  # heading: e_zc = +x
    np.testing.assert_allclose(w.point[2], st.r[2])  # default: the centre of mass


def test_sensor_torque_turns_with_its_frame(cfg):
    """A route with ``torque`` applies the sensor's torque as a couple, turned like its
    force (body: R t; heading: about the heading frame's axes), at the route's point."""
    routes = [Route(frame="body", torque=True, point=(0.05, 0.1, -0.1)),
              Route(character=1, frame="heading", torque=True)]
    router = Router(cfg.character, 2, routes, ["world", "world"], DT)
    w = _WorldInputs(2)
    st = _state(2, heading_deg=40.0)
    f, tq = np.array([3.0, -1.0, 2.0]), np.array([0.5, 0.25, -0.75])
    for i in range(2):
        router.consume(i, [ForceSample(t_arrival_ns=0, force=f, torque=tq)])
    a = router.apply(w, st)
    rot = st.rot[0]
    np.testing.assert_allclose(w.force[0], rot @ f, atol=1e-12)
    np.testing.assert_allclose(w.torque[0], rot @ tq, atol=1e-12)
    np.testing.assert_allclose(w.point[0], st.r[0] + rot @ [0.05, 0.1, -0.1], atol=1e-12)
    # heading frame: x and z turn with the heading (here the whole rotation), y stays up
    np.testing.assert_allclose(w.force[1], rot @ f, atol=1e-12)
    np.testing.assert_allclose(w.torque[1], rot @ tq, atol=1e-12)
    np.testing.assert_allclose(a.route_force, [rot @ f, rot @ f], atol=1e-12)
    assert a.route_active.tolist() == [True, True] and a.pushed.tolist() == [True, True]
    assert a.acts
    router.release(0)
    router.release(1)
    a = router.apply(w, st)  # the tick after: nothing acts, and the record says so
    assert not a.acts and not a.pushed.any() and not a.route_active.any()


def test_sample_extras_pick_character_point_and_frame(cfg):
    router = Router(cfg.character, 2, [Route()], ["world"], DT)
    w = _WorldInputs(2)
    st = _state(2, heading_deg=30.0)
    router.consume(0, [_sample([5, 0, 0], character=1, point_body=[0.0, 0.3, 0.15],
                               frame="world")])
    router.apply(w, st)
    assert not w.force[0].any()
    np.testing.assert_allclose(w.force[1], [5, 0, 0])
    np.testing.assert_allclose(w.point[1], st.r[1] + st.rot[1] @ [0, 0.3, 0.15])
    # a world point is attached to the body where it is, then moves with it
    router.consume(0, [_sample([5, 0, 0], t=MS, point_world=[0.1, 1.0, 0.2])])
    router.apply(w, st)
    moved = replace(st, r=st.r + [1.0, 0.0, 0.0])
    router.apply(w, moved)
    np.testing.assert_allclose(w.point[0], [1.1, 1.0, 0.2], atol=1e-12)
    # naming no character of this world: rejected, not applied, counted
    router.consume(0, [_sample([5, 0, 0], t=3 * MS, character=7)])
    assert router.counters[0].rejected == 1


def test_hold_invalid_and_nan_never_reach_the_world(cfg):
    router = Router(cfg.character, 1, [Route(hold_s=0.1)], ["world"], DT)
    w = _WorldInputs(1)
    st = _state()
    router.consume(0, [_sample([0, 0, -20])])
    for _ in range(50):  # held tick after tick
        router.apply(w, st)
        assert w.force[0, 2] == -20
    # invalid samples are never applied: the last valid one is held
    router.consume(0, [_sample([0, 0, -999], valid=False, t=50 * MS)])
    router.apply(w, st)
    assert w.force[0, 2] == -20 and router.counters[0].invalid == 1
    # of samples that arrived together, the newest valid one acts
    router.consume(0, [_sample([0, 0, -1], t=51 * MS), _sample([0, 0, -2], t=51 * MS),
                       _sample([0, 0, -50], valid=False, t=51 * MS)])
    router.apply(w, st)
    assert w.force[0, 2] == -2
    # the hold runs out hold_s after that sample, without a valid one
    for _ in range(99):
        router.apply(w, st)
    assert w.force[0, 2] == -2 and router.counters[0].expired == 1
    router.apply(w, st)
    assert not w.force.any()
    # a non-finite value that a buggy driver left marked valid is dropped, never applied
    router.consume(0, [_sample([np.nan, 0, 1], t=300 * MS)])
    router.apply(w, st)
    assert not w.force.any() and router.counters[0].nonfinite == 1
    # a real world refuses NaN itself, and the router never sends it one
    world = World(cfg, 1)
    router.consume(0, [_sample([np.inf, 0, 0], t=400 * MS)])
    router.apply(world, world.state())
    world.step()
    assert np.isfinite(world.state().r).all() and not world.held_force.any()


def test_two_pushes_on_one_character_keep_the_total_wrench(cfg):
    router = Router(cfg.character, 1, [Route(point=(0.1, 0.3, 0.1)), Route(point=(-0.2, -0.5, 0))],
                    ["world", "world"], DT)
    w = _WorldInputs(1)
    st = _state(heading_deg=20.0)
    f1, f2 = np.array([0.0, 0.0, -30.0]), np.array([10.0, 0.0, 40.0])
    router.consume(0, [_sample(f1)])
    router.consume(1, [_sample(f2)])
    a = router.apply(w, st)
    r = st.r[0]
    p1, p2 = a.route_point
    want = np.cross(p1 - r, f1) + np.cross(p2 - r, f2)
    got = np.cross(w.point[0] - r, w.force[0]) + w.torque[0]
    np.testing.assert_allclose(w.force[0], f1 + f2)
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_a_backlog_is_consumed_in_one_tick_with_all_its_impulse(cfg):
    """Issue 13: after a 50 ms stall the next tick takes the 50 samples that queued, and its
    step carries their whole impulse; then the ticks go on at the device's force."""
    router = Router(cfg.character, 1, [Route()], ["world"], DT)
    w = _WorldInputs(1)
    st = _state()
    for k in range(10):
        router.consume(0, [_sample([10, 0, 0], t=k * MS)])
        router.apply(w, st)
        assert w.force[0, 0] == 10
    router.consume(0, [_sample([10, 0, 0], t=k * MS) for k in range(10, 60)])  # the stall
    a = router.apply(w, st)
    np.testing.assert_allclose(a.route_impulse[0], [10 * 0.050, 0, 0], rtol=1e-12)
    for k in range(60, 65):
        router.consume(0, [_sample([10, 0, 0], t=k * MS)])
        router.apply(w, st)
        assert w.force[0, 0] == 10


def test_impulse_survives_any_loop_timing(cfg):
    """A 1 kHz push with a changing profile, consumed by a loop that runs late, drops
    ticks and runs catch-up ticks back to back (random but seeded): the impulse the world
    gets is the device's, and the force moves to a body point with its exact torque."""
    rng = np.random.default_rng(5)
    router = Router(cfg.character, 1, [Route(h=1.0, pos_deg=30.0, frame="body")], ["body"], DT)
    w = _WorldInputs(1)
    st = _state(heading_deg=40.0)
    n = 400
    t_s = np.arange(n) * MS + rng.integers(0, 300_000, n)  # arrival jitter up to 0.3 ms
    f_s = np.stack([np.sin(np.arange(n) / 30.0) * 50, np.zeros(n), np.cos(np.arange(n) / 50.0)
                    * 20], axis=1)
    f_s[-50:] = 0.0  # the push ends; the sensor goes on reading zero
    samples = [_sample(f, t=int(t)) for f, t in zip(f_s, t_s, strict=True)]
    got = np.zeros(3)
    moment = np.zeros(3)
    wall, k, ticks = 0, 0, 0
    while k < n:
        wall += int(rng.choice([MS, MS, MS, 3 * MS, 12 * MS, 0]))  # late, very late, catch-up
        batch = []
        while k < n and t_s[k] <= wall:
            batch.append(samples[k])
            k += 1
        router.consume(0, batch)
        a = router.apply(w, st)
        ticks += 1
        if a is not None:
            got += a.route_impulse[0]
            moment += np.cross(w.point[0] - st.r[0], w.force[0] * DT) + w.torque[0] * DT
    assert ticks < n / 2  # the loop ran at well under the device's rate
    rot = st.rot[0]
    want = rot @ (f_s[:-1] * np.diff(t_s)[:, None] * 1e-9).sum(axis=0)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    arm = rot @ surface_point(cfg.character, 1.0, math.radians(30.0))
    np.testing.assert_allclose(moment, np.cross(arm, want), rtol=1e-9, atol=1e-12)


def test_a_paused_world_takes_no_impulse(cfg):
    router = Router(cfg.character, 1, [Route()], ["world"], DT)
    w = _WorldInputs(1)
    st = _state()
    router.consume(0, [_sample([10, 0, 0], t=0)])
    router.apply(w, st)
    for k in range(1, 20):  # paused: read, not applied
        router.consume(0, [_sample([99, 0, 0], t=k * MS)])
        router.skip()
    router.consume(0, [_sample([10, 0, 0], t=20 * MS)])
    a = router.apply(w, st)
    assert a.route_force[0, 0] == 10


def test_route_parsing():
    url, frag = split_fragment("bota:///dev/ttyUSB0?sinc=26#character=1&h=1.2&pos_deg=30")
    assert url == "bota:///dev/ttyUSB0?sinc=26"
    r = Route.from_mapping(frag, "--device", 2)
    assert (r.character, r.h, r.pos_deg) == (1, 1.2, 30.0)
    assert Route.from_mapping({"point": "0,0.2,0.1", "frame": "body", "torque": "true"},
                              "x", 1).point == (0.0, 0.2, 0.1)
    for bad, msg in [({"character": "3"}, "character index 0 to 1"),
                     ({"frame": "up"}, "must be one of"),
                     ({"hieght": "1"}, "unknown route key"),
                     ({"point": "1,2"}, "3 numbers"),
                     ({"point": "0,0,0", "h": "1"}, "not both"),
                     ({"hold_s": "-1"}, ">= 0")]:
        with pytest.raises(ConfigError, match=msg):
            Route.from_mapping(bad, "--device 'x'", 2)
    with pytest.raises(ConfigError, match="not key=value"):
        split_fragment("mock://sine#character")


def test_samples_before_the_loop_started_integrate_alike_on_either_clock(cfg):
    """A device delivers before the first tick (it opens before the loop starts). Live, the
    stamps are absolute (perf_counter_ns); a replay feeds them relative to the start. With
    the router's clock started at each one's t0 the first steps get the same impulses, to
    the bit (before, the live first step integrated from the last stamp, the replay's
    from 0)."""
    t0_live = 123_456_789_000
    out = []
    for t0 in (t0_live, 0):
        router = Router(cfg.character, 1, [Route()], ["world"], 0.001)
        router.start(t0)
        w = _WorldInputs(1)
        st = _state()
        # 30 ms of 100 N samples at 1 kHz, the last 2 ms before the first tick
        router.consume(0, [_sample([0, 0, -100.0 - k], t=t0 - (30 - k) * 1_000_000 + 7)
                           for k in range(29)])
        forces = []
        for _ in range(3):
            router.apply(w, st)
            forces.append(w.force.copy())
        out.append(np.array(forces))
    assert np.array_equal(out[0], out[1])
    assert out[0][0, 0, 2] < -100 * 25  # the backlog's impulse went into the first step


@pytest.mark.parametrize("route, extras", [
    (Route(h=1.0, pos_deg=30.0, frame="body", torque=True), {}),
    (Route(frame="world", hold_s=0.02), {}),
    (Route(frame="heading"), {}),
    (Route(), {"point_world": [0.1, 1.2, 0.05], "frame": "body"}),
    (Route(), {"impact": 3, "h": 1.0, "pos_deg": 0.0, "dir_deg": 45.0, "magnitude": 80.0}),
], ids=["body+torque", "world, short hold", "heading", "world point", "mock impact"])
def test_a_sample_held_through_whole_steps_gives_the_bits_of_the_full_integration(
        cfg, route, extras):
    """Between samples (10 ms apart, as a slow sensor or the bench's probes) a held sample
    acts over whole steps: the router reuses its packed piece. Fed the same samples at the
    same ticks, a router made to integrate every tick afresh hands the world the same bits,
    tick by tick, under a loop that runs late, drops and catches up."""
    rng = np.random.default_rng(11)
    routers = [Router(cfg.character, 1, [route], ["world"], DT) for _ in range(2)]
    worlds = [_WorldInputs(1) for _ in range(2)]
    t_s = np.arange(60) * 10 * MS + rng.integers(0, 2 * MS, 60)
    forces = rng.normal(scale=40.0, size=(60, 3))
    wall, k, reused = 0, 0, 0
    for tick in range(900):
        wall += int(rng.choice([MS] * 8 + [3 * MS, 0]))
        batch = []
        while k < len(t_s) and t_s[k] <= wall:
            batch.append(k)
            k += 1
        heading = 40.0 + 0.05 * tick  # the character turns: a heading frame follows it
        st = _state(heading_deg=heading, r=(0.001 * tick, 0.8, 0.0))
        out = []
        for j, (router, w) in enumerate(zip(routers, worlds, strict=True)):
            router.consume(0, [_sample(forces[i], t=int(t_s[i]), **extras) for i in batch])
            held = router.held[0]
            if j == 0:
                reused += held is not None and held.piece is not None and not batch
            elif held is not None:
                held.piece = None  # integrate afresh
            out.append(router.apply(w, st))
        a, b = out
        assert (a is None) == (b is None), tick
        if a is not None:
            assert a.buf.tobytes() == b.buf.tobytes(), tick
        for name in ("force", "point", "torque"):
            assert getattr(worlds[0], name).tobytes() == getattr(worlds[1], name).tobytes()
    if route.frame == "heading" and "impact" not in extras:
        assert reused == 0  # the heading it follows changes: integrated every tick
    else:
        assert reused > 300
