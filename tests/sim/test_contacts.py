"""sim.contacts: the contacts MuJoCo resolved on each character and the floor's centre of
pressure, what the renderer's physics overlay draws (World.contacts)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sim.config import load_sim_config
from sim.contacts import CONTACT_SLOTS, FLAT_SIZE, Contacts
from sim.controller import _ellipse_norm
from sim.impacts import parse_impact
from sim.state import FALLEN, UPRIGHT
from sim.trajectory import CONTACT_COLUMNS
from sim.world import World

# character 0 stands, 1 takes a weak push (steps back and stands), 2 a strong one (falls)
PUSHES = ("at=0.3,force=weak,h=1.0,pos=0,dir=0,id=1", "at=0.3,force=strong,h=1.0,pos=0,dir=0,id=2")


def _world() -> World:
    cfg = load_sim_config()
    cfg = replace(cfg, world=replace(cfg.world, spacing=6.0, character_contacts=False))
    world = World(cfg, 3)
    for spec in PUSHES:
        world.schedule_impact(parse_impact(spec, cfg, 3))
    return world


@pytest.fixture(scope="module")
def run():
    """(world, samples): every 20 ms for 2.5 s, the state, controller facts and contacts."""
    world = _world()
    samples = []
    for k in range(2500):
        world.step()
        if k % 20 == 19:
            ctrl = world.controller
            samples.append((world.state(), ctrl.state.copy(), ctrl.foot.copy(),
                            world.contacts(), world.data.geom_xpos.copy(),
                            world.data.geom_xmat.copy()))
    return world, samples


def test_standing_the_feet_touch_the_floor_at_the_capsules_ends_carrying_the_weight(run):
    world, samples = run
    s, state, _, c, xpos, xmat = samples[5]  # 0.12 s: all three stand still
    assert (state == UPRIGHT).all()
    weight = world.cfg.character.mass * world.cfg.world.gravity
    feet = world.layout.char_geoms[:, 1]
    radius, half = world.model.geom_size[feet[0], :2]
    for i in range(3):
        on = np.linalg.norm(c.force[i], axis=1) > 0
        assert on.sum() == 2  # the two ends of the feet capsule
        assert np.allclose(c.point[i, on, 1], 0.0, atol=2e-3)  # on the floor
        axis = xmat[feet[i]].reshape(3, 3)[:, 2]  # a capsule runs along its local z
        ends = xpos[feet[i]] + np.outer([-half, half], axis) - [0.0, radius, 0.0]
        d = np.linalg.norm(c.point[i, on][:, None] - ends[None], axis=2).min(axis=1)
        assert d.max() < 5e-3
        assert np.allclose(c.force[i, on, ::2], 0.0) and (c.force[i, on, 1] > 0).all()
        assert c.force[i, :, 1].sum() == pytest.approx(weight, rel=0.05)
        assert c.normal[i] == pytest.approx(c.force[i, :, 1].sum())
    assert not c.force[:, 2:].any()  # the slots beyond are empty


def test_lying_the_trunk_touches_the_floor(run):
    world, samples = run
    trunk = world.layout.char_geoms[2, 0]
    semi = world.model.geom_size[trunk]
    lying = [x for x in samples if x[1][2] == FALLEN]
    assert len(lying) > 5
    for _, _, _, c, xpos, xmat in lying:
        on = np.linalg.norm(c.force[2], axis=1) > 0
        assert on.any()
        p = c.point[2, on][0]  # the strongest: on the trunk, on the floor
        assert abs(p[1]) < 0.01
        local = xmat[trunk].reshape(3, 3).T @ (p - xpos[trunk])
        assert np.sum((local / semi) ** 2) == pytest.approx(1.0, abs=0.1)
        assert (c.force[2, on, 1] > 0).all()


def test_the_cop_is_beta_within_the_stance_foots_region_while_upright_else_the_contacts(run):
    world, samples = run
    k = world.cfg.controller
    axes = np.array([[k.cop_front, k.cop_back, k.cop_side]])
    stepped = 0
    for s, state, foot, c, _, _ in samples:
        up = state == UPRIGHT
        assert np.array_equal(c.foot[up], foot[up])
        heading = np.stack([np.sin(-s.theta[:, 1]), np.cos(-s.theta[:, 1])], axis=1)
        inside = _ellipse_norm((c.cop - foot)[None], heading, axes)[0]
        assert (inside[up] <= 1.0 + 1e-6).all()
        stepped += int(np.linalg.norm(foot[1] - s.r[1, ::2]) > 0.05)
        down = ~up & (c.normal > 0)
        for i in np.flatnonzero(down):  # the contacts' force-weighted mean
            on = c.force[i, :, 1] > 0
            mean = (c.point[i, on][:, ::2] * c.force[i, on, 1:2]).sum(0) / c.force[i, on, 1].sum()
            assert np.allclose(c.cop[i], mean, atol=1e-6)
    assert stepped > 0  # the weak push moved the stance foot away from under the body


def test_reading_the_contacts_changes_nothing_and_they_flatten_to_the_csv_columns(run):
    _, samples = run
    quiet = _world()
    for _ in range(2500):
        quiet.step()
    assert np.array_equal(quiet.state().r, samples[-1][0].r)  # read every 20 steps or never
    c = samples[-1][3]
    assert len(CONTACT_COLUMNS) == FLAT_SIZE and c.flat().shape == (3, FLAT_SIZE)
    back = Contacts.from_flat(c.flat())
    for name in ("point", "force", "cop", "normal", "foot"):
        assert np.array_equal(getattr(back, name), getattr(c, name)), name
    assert back.point.shape == (3, CONTACT_SLOTS, 3)
