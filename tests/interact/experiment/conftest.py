"""Shared runs for the experiment's tests: a short protocol and one small batch of trials,
simulated once per session (the full grid runs in `interact experiment impacts`)."""

from __future__ import annotations

import pytest

from interact.experiment.design import figure9_grid, load_protocol
from interact.experiment.trials import run_batch, trial_specs

SHORT = """
[trials]
window = 2.5
rest_hold = 0.3
fps = 30.0
spacing = 6.0

[nuisance]
push_time = [0.3, 0.5]
"""
# a few conditions that look different: strong and weak at the chest, a strong off-axis
# push at the feet, a weak one below the centre of mass
LABELS = ("pos=+0 dir=+0 h=1.0 strong", "pos=+0 dir=+0 h=1.0 weak",
          "pos=+45 dir=-45 h=0.0 strong", "pos=-45 dir=+45 h=0.5 weak")


@pytest.fixture(scope="session")
def short_protocol(tmp_path_factory):
    path = tmp_path_factory.mktemp("experiment") / "short.toml"
    path.write_text(SHORT)
    return load_protocol(path)


@pytest.fixture(scope="session")
def few_conditions():
    by_label = {c.label: c for c in figure9_grid()}
    return [by_label[label] for label in LABELS]


@pytest.fixture(scope="session")
def small_batch(cfg, short_protocol, few_conditions):
    """One seed's trials of the few conditions, in one world."""
    grid = figure9_grid()
    (specs,) = trial_specs(cfg, short_protocol, [3], few_conditions, grid)
    return run_batch(cfg, short_protocol, specs)
