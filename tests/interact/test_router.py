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
        self.force = np.zeros((n, 3))
        self.point = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))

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
    router = Router(ch, 3, routes, ["world", "world", "world"])
    w = _WorldInputs(3)
    st = _state(3, heading_deg=90.0)  # facing +x
    router.consume(0, [_sample([0, 0, -10])], 0.0)
    router.consume(1, [_sample([0, 0, -10])], 0.0)
    router.consume(2, [_sample([0, 0, -10])], 0.0)  # "backwards" in the heading frame
    router.apply(w, st, 0.0)
    rot = st.rot[0]
    np.testing.assert_allclose(w.force[0], [0, 0, -10])  # world frame: as given
    np.testing.assert_allclose(w.point[0], st.r[0] + rot @ [0, 0.2, 0.1])
    np.testing.assert_allclose(w.force[1], rot @ [0, 0, -10], atol=1e-12)  # body frame
    p_body = surface_point(ch, 1.0, math.radians(90.0))[0]
    np.testing.assert_allclose(w.point[1], st.r[1] + rot @ p_body)
    np.testing.assert_allclose(w.force[2], [-10, 0, 0], atol=1e-12)  # heading: e_zc = +x
    np.testing.assert_allclose(w.point[2], st.r[2])  # default: the centre of mass


def test_sample_extras_pick_character_point_and_frame(cfg):
    router = Router(cfg.character, 2, [Route()], ["world"])
    w = _WorldInputs(2)
    st = _state(2, heading_deg=30.0)
    router.consume(0, [_sample([5, 0, 0], character=1, point_body=[0.0, 0.3, 0.15],
                               frame="world")], 0.0)
    router.apply(w, st, 0.0)
    assert not w.force[0].any()
    np.testing.assert_allclose(w.force[1], [5, 0, 0])
    np.testing.assert_allclose(w.point[1], st.r[1] + st.rot[1] @ [0, 0.3, 0.15])
    # a world point is attached to the body where it is, then moves with it
    router.consume(0, [_sample([5, 0, 0], point_world=[0.1, 1.0, 0.2])], 0.001)
    router.apply(w, st, 0.001)
    moved = replace(st, r=st.r + [1.0, 0.0, 0.0])
    router.apply(w, moved, 0.002)
    np.testing.assert_allclose(w.point[0], [1.1, 1.0, 0.2], atol=1e-12)
    # naming no character of this world: rejected, not applied, counted
    router.consume(0, [_sample([5, 0, 0], character=7)], 0.003)
    assert router.counters[0].rejected == 1


def test_hold_invalid_and_nan_never_reach_the_world(cfg):
    router = Router(cfg.character, 1, [Route(hold_s=0.1)], ["world"])
    w = _WorldInputs(1)
    st = _state()
    router.consume(0, [_sample([0, 0, -20])], 0.0)
    router.apply(w, st, 0.0)
    assert w.force[0, 2] == -20
    # invalid samples are never applied: the last valid one is held
    router.consume(0, [_sample([0, 0, -999], valid=False)], 0.05)
    router.apply(w, st, 0.05)
    assert w.force[0, 2] == -20 and router.counters[0].invalid == 1
    # the newest valid sample of a batch wins
    router.consume(0, [_sample([0, 0, -1]), _sample([0, 0, -2]),
                       _sample([0, 0, -50], valid=False)], 0.06)
    router.apply(w, st, 0.06)
    assert w.force[0, 2] == -2
    # the hold runs out after hold_s without a valid sample
    router.apply(w, st, 0.2)
    assert not w.force.any() and router.counters[0].expired == 1
    # a non-finite value that a buggy driver left marked valid is dropped, never applied
    router.consume(0, [_sample([np.nan, 0, 1])], 0.3)
    router.apply(w, st, 0.3)
    assert not w.force.any() and router.counters[0].nonfinite == 1
    # a real world refuses NaN itself, and the router never sends it one
    world = World(cfg, 1)
    router.consume(0, [_sample([np.inf, 0, 0])], 0.4)
    router.apply(world, world.state(), 0.4)
    world.step()
    assert np.isfinite(world.state().r).all() and not world.held_force.any()


def test_two_pushes_on_one_character_keep_the_total_wrench(cfg):
    router = Router(cfg.character, 1, [Route(point=(0.1, 0.3, 0.1)), Route(point=(-0.2, -0.5, 0))],
                    ["world", "world"])
    w = _WorldInputs(1)
    st = _state(heading_deg=20.0)
    f1, f2 = np.array([0.0, 0.0, -30.0]), np.array([10.0, 0.0, 40.0])
    router.consume(0, [_sample(f1)], 0.0)
    router.consume(1, [_sample(f2)], 0.0)
    a = router.apply(w, st, 0.0)
    r = st.r[0]
    p1, p2 = a.route_point
    want = np.cross(p1 - r, f1) + np.cross(p2 - r, f2)
    got = np.cross(w.point[0] - r, w.force[0]) + w.torque[0]
    np.testing.assert_allclose(w.force[0], f1 + f2)
    np.testing.assert_allclose(got, want, atol=1e-12)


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
