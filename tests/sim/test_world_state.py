"""A world's state saved and restored (replaying a push), and new settings taken over live."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sim.config import load_sim_config
from sim.state import FALLEN, FALLING, UPRIGHT
from sim.world import World


def _push_and_watch(world: World, ticks: int) -> np.ndarray:
    """A 0.1 s push on each of two characters (one falls and lies, one steps), then what follows:
    every step's rigid-body state, controller state and behaviour."""
    rows = []
    for k in range(ticks):
        if k < 100:
            world.set_external_force([0, 1], np.array([[0.0, 0.0, -800.0], [150.0, 0.0, 0.0]]),
                                     world.state().r + [0.0, 0.4, 0.0])
        elif k == 100:
            world.clear_external_forces()
        world.step()
        s = world.state()
        rows.append(np.concatenate([[s.time], s.r.ravel(), s.quat.ravel(), s.rdot.ravel(),
                                    s.theta_dot.ravel(), s.state, s.behavior]))
    return np.array(rows)


def test_a_restored_world_steps_exactly_as_it_did(cfg):
    """Through falling, lying (friction switched on) and the AI's wait: bit for bit, twice."""
    world = World(cfg, 2)
    world.run(0.3)
    saved = world.save_state()
    first = _push_and_watch(world, 1300)
    n = 2
    states = first[:, -2 * n:-n]
    assert {UPRIGHT, FALLING, FALLEN} <= set(states.ravel().tolist())
    for _ in range(2):
        world.restore_state(saved)
        assert world.time == pytest.approx(0.3)
        np.testing.assert_array_equal(_push_and_watch(world, 1300), first)


def test_a_state_restores_into_a_world_built_alike_and_not_into_another(cfg):
    world = World(cfg, 2)
    world.run(0.2)
    saved = world.save_state()
    first = _push_and_watch(world, 300)
    twin = World(cfg, 2)
    twin.restore_state(saved)
    np.testing.assert_array_equal(_push_and_watch(twin, 300), first)
    with pytest.raises(ValueError, match="different world"):
        World(cfg, 3).restore_state(saved)


def test_reconfigure_takes_the_gains_and_keeps_the_state(cfg):
    """New controller and AI settings act at once on the running state machine; a table that
    builds the model is named for a restart and left as it was."""
    world = World(cfg, 1)
    world.set_external_force([0], np.array([[0.0, 0.0, -400.0]]), world.state().r + [0, 0.4, 0])
    world.run(0.1)
    world.clear_external_forces()
    ctrl = world.controller
    while ctrl.state[0] == UPRIGHT and world.time < 2.0:
        world.step()
    state, since = ctrl.state.copy(), ctrl.state_since.copy()
    assert state[0] != UPRIGHT
    gains = ctrl.gains
    new = replace(cfg, controller=replace(cfg.controller, trunk_kp=60.0),
                  ai=replace(cfg.ai, fallen_wait=3.0),
                  character=replace(cfg.character, mass=50.0))
    assert world.reconfigure(new) == ["character"]
    assert world.controller is ctrl and world.cfg.character == cfg.character
    assert ctrl.gains != gains
    assert ctrl.cfg.controller.trunk_kp == 60.0 and world.ai.cfg.ai.fallen_wait == 3.0
    np.testing.assert_array_equal(ctrl.state, state)
    np.testing.assert_array_equal(ctrl.state_since, since)
    off = replace(cfg, controller=replace(cfg.controller, enabled=False))
    assert world.reconfigure(off) == ["controller.enabled"] and world.controller is ctrl


def test_a_restored_push_runs_with_the_settings_of_now(cfg):
    """Replaying a push after new gains: the state of then, the settings of now."""
    world = World(cfg, 2)
    saved = world.save_state()
    before = _push_and_watch(world, 800)
    world.reconfigure(replace(cfg, controller=replace(cfg.controller, trunk_kp=60.0)))
    world.restore_state(saved)
    assert world.controller.cfg.controller.trunk_kp == 60.0
    after = _push_and_watch(world, 800)
    assert not np.array_equal(after, before)
    fresh = World(replace(cfg, controller=replace(cfg.controller, trunk_kp=60.0)), 2)
    np.testing.assert_array_equal(_push_and_watch(fresh, 800), after)


@pytest.fixture(scope="module")
def cfg():
    return load_sim_config()
