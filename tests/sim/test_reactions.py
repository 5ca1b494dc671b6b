"""Reactions that read like the paper's, on the shipped config: balance recovery that stops or
falls but never glides, impacts where Figure 9 puts them, visible pivots in the sense of the
torque, and weak and strong presets that behave as stated (issue 17). Every condition is a
character of one world, simulated once for the module."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sim.config import load_sim_config
from sim.impacts import Impact, impact_geometry
from sim.state import heading_vector
from sim.world import World
from tests.sim.conftest import isolated, push, run_conditions

CFG = load_sim_config()
PUSH_AT, PUSH_END = 0.5, 0.5 + CFG.impacts.duration
SWEEP = tuple(range(200, int(CFG.impacts.strong) + 1, 50))
FIG9 = tuple(itertools.product((0.0, 0.5, 1.0), (-45.0, 0.0, 45.0), (-45.0, 0.0, 45.0)))
PAIRS = tuple(itertools.product((-45.0, 0.0, 45.0), (-45.0, 0.0, 45.0)))
SHORT = 0.005  # s: a push too short for the controller to answer


@pytest.fixture(scope="module")
def runs():
    conditions = {("sweep", f): push(float(f)) for f in SWEEP}
    for strength in ("weak", "strong"):
        force = CFG.impacts.magnitude(strength)
        for h, pos, d in FIG9:
            conditions[(strength, h, pos, d)] = push(force, h=h, pos=pos, dir=d)
    for pos, d in PAIRS:
        conditions[("short", pos, d)] = Impact(at=PUSH_AT, force=CFG.impacts.strong,
                                               duration=SHORT, h=0.8, pos_deg=pos, dir_deg=d)
    conditions[("side",)] = push(CFG.impacts.strong, h=1.0, pos=90.0)
    return run_conditions(conditions, seconds=5.0, every=5)


def _fell(tr) -> bool:
    return any(s != "upright" for s in tr.state)


def _displacement(tr) -> float:
    d = tr.r[-1] - tr.r[0]
    return float(np.hypot(d[0], d[2]))


def _first(mask: np.ndarray) -> int:
    return int(np.argmax(mask)) if mask.any() else len(mask)


def test_stronger_chest_pushes_step_farther_or_fall_sooner_and_never_glide(runs):
    stood, fell = [], []
    for f in SWEEP:
        tr = runs[("sweep", f)]
        end = _first(tr.t >= PUSH_END - 1e-9)
        if _fell(tr):
            fell.append(tr.t[_first(tr.tilt > CFG.controller.fall_tilt)])
        else:
            assert not fell, f"{f} N stands after a weaker push fell"
            stood.append(_displacement(tr))
        # From the push's end until it falls: no glide. The speed peaks within 0.5 s and
        # never exceeds 1.6 times the speed just after the push.
        until = max(_first(np.array([s != "upright" for s in tr.state])), end + 1)
        speed = tr.speed[end:until]
        assert tr.t[end + int(np.argmax(speed))] - PUSH_END <= 0.5 + 1e-9, f
        assert speed.max() <= 1.6 * speed[0], (f, speed[0], speed.max())
    assert len(stood) >= 3 and np.all(np.diff(stood) >= 0), stood
    assert len(fell) >= 2 and np.all(np.diff(fell) < 0), fell


@pytest.mark.parametrize("h", [0.0, 0.05, 0.1, 0.3, 0.5, 1.0, 1.5])
@pytest.mark.parametrize("pos", [-45.0, 0.0, 45.0, 90.0])
def test_the_point_is_on_the_outline_at_h_and_pos_and_the_force_along_pos_plus_dir(h, pos):
    ch = CFG.character
    for d in (-45.0, 0.0, 45.0):
        point, force = impact_geometry(ch, Impact(0.0, 100.0, 0.1, h, pos, d))
        assert point[1] == pytest.approx(h - ch.com_height)
        assert np.hypot(point[0], point[2]) > 0.01  # off the axis, at every height
        assert math.degrees(math.atan2(point[0], point[2])) == pytest.approx(pos, abs=1e-9)
        a = math.radians(pos + d + 180.0)
        np.testing.assert_allclose(force, 100.0 * np.array([math.sin(a), 0.0, math.cos(a)]),
                                   atol=1e-9)
    if h == 0.0:  # on the feet's outline seen from above: a stadium across the body
        x, z = abs(point[0]), abs(point[2])
        r, half = ch.foot_radius, ch.foot_half_width
        edge = z - r if x <= half else math.hypot(x - half, z) - r
        assert edge == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(("pos", "d"), PAIRS)
def test_a_short_push_at_the_centre_of_mass_moves_it_away_from_the_pusher(runs, pos, d):
    tr = runs[("short", pos, d)]
    before, after = _first(tr.t >= PUSH_AT - 1e-9), _first(tr.t >= PUSH_AT + SHORT - 1e-9)
    dv = tr.v[after] - tr.v[before]
    a = math.radians(pos + d + 180.0)
    angle = math.degrees(math.atan2(dv[0] * math.cos(a) - dv[2] * math.sin(a),
                                    dv[0] * math.sin(a) + dv[2] * math.cos(a)))
    assert np.hypot(dv[0], dv[2]) > 0.5 * CFG.impacts.strong * SHORT / CFG.character.mass
    assert abs(angle) < 5.0, (pos, d, angle)


@pytest.mark.parametrize("strength", ["weak", "strong"])
def test_pushes_at_the_feet_off_the_axis_mirror_and_differ_from_the_centre(runs, strength):
    left, centre, right = (runs[(strength, 0.0, pos, 0.0)] for pos in (45.0, 0.0, -45.0))
    rel = {k: tr.r - tr.r[0] for k, tr in (("l", left), ("c", centre), ("r", right))}
    np.testing.assert_allclose(rel["l"][:, 0], -rel["r"][:, 0], atol=0.02)
    np.testing.assert_allclose(rel["l"][:, 2], rel["r"][:, 2], atol=0.02)
    np.testing.assert_allclose(left.theta[:, [0, 1]], -right.theta[:, [0, 1]],
                               atol=math.radians(2.0))
    np.testing.assert_allclose(left.theta[:, 2], right.theta[:, 2], atol=math.radians(2.0))
    # pos = +45 (the front left) pushes toward the back right: it moves off the centre's line.
    soon = _first(left.t >= PUSH_END + 0.2)
    way = {k: math.degrees(math.atan2(v[soon, 0], -v[soon, 2])) for k, v in rel.items()}
    assert way["l"] < way["c"] - 20.0 and way["r"] > way["c"] + 20.0, way


def _yaw_torque(h: float, pos: float, d: float) -> float:
    point, force = impact_geometry(CFG.character, Impact(0.0, CFG.impacts.strong, 0.1, h,
                                                         pos, d))
    return float(np.cross(point, force)[1])


def _turn_at_landing(tr) -> tuple[float, int]:
    """θy's change from the push to the trunk's first touch of the floor (deg), and when."""
    start, down = _first(tr.t >= PUSH_AT - 1e-9), _first(tr.trunk_on_floor)
    assert down < len(tr.t), "the trunk never reached the floor"
    return math.degrees(tr.theta[down, 1] - tr.theta[start, 1]), down


def test_an_off_centre_strong_push_pivots_it_in_the_sense_of_the_torque(runs):
    turns = {}
    for d in (45.0, -45.0):
        turns[d], _ = _turn_at_landing(runs[("strong", 1.0, 0.0, d)])
        # θy grows clockwise seen from above, i.e. against a torque about +y.
        assert np.sign(turns[d]) == -np.sign(_yaw_torque(1.0, 0.0, d)), turns
        assert abs(turns[d]) >= 10.0, turns
    assert np.sign(turns[45.0]) != np.sign(turns[-45.0])


def test_a_sideways_fall_does_not_roll_about_the_vertical(runs):
    tr = runs[("side",)]
    turn, down = _turn_at_landing(tr)
    assert abs(tr.theta[down, 0]) > abs(tr.theta[down, 2]), "not a sideways fall"
    assert abs(turn) < 30.0, turn


@pytest.mark.parametrize(("h", "pos", "d"), FIG9)
def test_weak_steps_visibly_and_stands_strong_at_the_chest_falls(runs, h, pos, d):
    weak = runs[("weak", h, pos, d)]
    assert not _fell(weak)
    assert _displacement(weak) >= 0.15 or weak.tilt.max() >= math.radians(5.0), (
        _displacement(weak), math.degrees(weak.tilt.max()))
    if h == 1.0:
        strong = runs[("strong", h, pos, d)]
        assert _fell(strong) and strong.trunk_on_floor.any()


def test_the_centre_of_pressure_stays_in_the_feet_ellipse_whatever_the_direction():
    """β lies in the stance foot's ellipse of the heading frame: a diagonal push gets no more
    room than a straight or a sideways one, and each uses it up to the edge."""
    k = CFG.controller
    world = World(isolated(CFG), 3)
    for i, pos in enumerate((0.0, 45.0, 90.0)):
        world.schedule_impact(Impact(PUSH_AT, CFG.impacts.weak, 0.1, 1.0, pos, 0.0, id=i))
    ctrl, widest = world.controller, np.zeros(3)
    for _ in range(1500):
        world.step()
        h = heading_vector(world.state().quat)
        d = ctrl.cop - ctrl.foot
        fwd = d[:, 0] * h[:, 0] + d[:, 1] * h[:, 1]
        lat = d[:, 0] * h[:, 1] - d[:, 1] * h[:, 0]
        front = np.where(fwd > 0, k.cop_front, k.cop_back)
        widest = np.maximum(widest, np.hypot(fwd / front, lat / k.cop_side))
    # (read a step later than the controller saw the heading, hence the 1e-4)
    assert np.all(widest <= 1.0 + 1e-4) and np.all(widest > 0.99), widest


def test_the_ais_heading_goal_turns_it_slowly_once_it_stands():
    """A goal heading is a turn at most turn_rate_deg per second, none while stepping, and
    no faster than the stance's torsional friction can spin the paper's 10 kg m^2."""
    world = World(CFG, 1)
    world.schedule_impact(Impact(0.2, CFG.impacts.weak, 0.1, 1.0, 0.0, 0.0))
    world.run(0.25)  # it is reacting: stepping back
    world.ai.set_goal([0], heading=math.radians(60.0))
    rates, stepping = [], []
    for _ in range(7000):
        world.step()
        rates.append(abs(world.state().omega[0, 1]))
        stepping.append(world.controller.swing_end[0] < np.inf)
    rates, stepping = np.array(rates), np.array(stepping)
    assert stepping.any() and np.all(rates[stepping] < math.radians(2.0))
    assert rates.max() <= CFG.controller.turn_rate * 1.05
    assert abs(math.degrees(world.state().theta[0, 1]) - 60.0) < 2.0
