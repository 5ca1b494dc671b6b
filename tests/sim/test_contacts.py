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


def _both(world: World) -> tuple[Contacts, Contacts]:
    """The world's contacts as it reads them (compiled) and by the numpy reference."""
    from sim.contacts import read_contacts

    return world.contacts(), read_contacts(world.model, world.data, world.layout,
                                           world.controller, world._support,
                                           world._geom_owner)


def _assert_same(a: Contacts, b: Contacts, where: str) -> None:
    for name in ("point", "force", "cop", "normal", "foot"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), (where, name)


def test_the_compiled_contacts_are_the_numpy_ones_to_the_bit_on_random_contact_lists():
    """sim.kernels.contacts against the numpy reference on made-up contact lists: more
    contacts than slots, ties, characters as geom 1 and 2, unowned geoms, zero and negative
    forces, contacts without a constraint (address -1)."""
    from types import SimpleNamespace

    from sim import kernels
    from sim.contacts import _contact_slots

    rng = np.random.default_rng(7)
    n, ngeom = 3, 12
    for trial in range(400):
        owner = rng.integers(0, n + 1, ngeom)  # n: no character's
        ncon, nefc = int(rng.integers(0, 25)), 40
        con = SimpleNamespace(geom=rng.integers(0, ngeom, (ncon, 2)),
                              pos=rng.normal(size=(ncon, 3)), frame=rng.normal(size=(ncon, 9)),
                              efc_address=rng.integers(-1, nefc, ncon))
        efc_force = rng.choice([-1.0, 0.0, 0.5, 2.0, 2.0, 7.25], nefc)  # ties on purpose
        want_p, want_f = np.zeros((n, CONTACT_SLOTS, 3)), np.zeros((n, CONTACT_SLOTS, 3))
        if ncon:
            _contact_slots(con, efc_force, owner, want_p, want_f)
        kin = rng.normal(size=(n, kernels.KIN_WIDTH))
        state = rng.integers(0, 4, n)
        ctrl_cop, ctrl_foot = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
        got = [np.full((n, CONTACT_SLOTS, 3), np.nan), np.full((n, CONTACT_SLOTS, 3), np.nan),
               np.empty((n, 2)), np.empty(n), np.empty((n, 2))]
        kernels.contacts(con.geom, con.pos, con.frame, con.efc_address, efc_force, owner,
                         kin, state, ctrl_cop, ctrl_foot, *got)
        assert np.array_equal(got[0], want_p) and np.array_equal(got[1], want_f), trial
        balancing = (state == UPRIGHT) & (kin[:, kernels.KIN_FN] > 0)
        alpha = kin[:, [kernels.KIN_ALPHA, kernels.KIN_ALPHA + 2]]
        assert np.array_equal(got[2], np.where(balancing[:, None], ctrl_cop, alpha))
        assert np.array_equal(got[3], kin[:, kernels.KIN_FN])
        assert np.array_equal(got[4], ctrl_foot)


def test_the_world_reads_the_contacts_compiled_as_the_numpy_reads_them():
    """Three characters close together with contacts between them, one pushed into the
    others and falling: at every step the world's (compiled) contacts are the reference's."""
    cfg = load_sim_config()
    cfg = replace(cfg, world=replace(cfg.world, spacing=0.5, character_contacts=True))
    world = World(cfg, 3)
    world.schedule_impact(parse_impact("at=0.1,force=strong,h=1.0,pos=0,dir=90,id=1", cfg, 3))
    between = 0
    for k in range(2000):
        world.step()
        _assert_same(*_both(world), f"step {k}")
        if world.data.ncon:
            owner = world._geom_owner[world.data.contact.geom]
            between += int(np.count_nonzero(owner[:, 0] < 3))
    assert between > 50  # characters touched each other (a character as geom 1)
