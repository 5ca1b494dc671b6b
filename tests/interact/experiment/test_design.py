"""The experiment's design: Figure 9's grid, the scoring of §6.3, seeds and nuisance."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from common.configfile import CONFIG_DIR, load_toml
from common.errors import ConfigError, UserError
from common.impacts import ImpactPresets
from common.settings import file_keys
from interact.experiment.design import (
    PARAMETERS,
    NuisanceSettings,
    Protocol,
    TrialSettings,
    draw_trial,
    figure9_grid,
    load_protocol,
    select_conditions,
    split_seeds,
)
from interact.experiment.observer import normalised_distance, score


def test_the_grid_is_exactly_figure_9():
    grid = figure9_grid()
    assert len(grid) == 54 == len(set(grid))
    cells = {(c.pos, c.dir, c.h, c.force) for c in grid}
    assert cells == set(itertools.product((-45.0, 0.0, 45.0), (-45.0, 0.0, 45.0),
                                          (0.0, 0.5, 1.0), ("weak", "strong")))
    # the four estimated parameters and their minimum intervals (§6.3)
    assert [(p.key, p.interval) for p in PARAMETERS] == [
        ("pos", 45.0), ("dir_plus_pos", 45.0), ("h", 0.5), ("force", 1.0)]
    assert sorted({c.value("dir_plus_pos") for c in grid}) == [-90, -45, 0, 45, 90]


def test_distances_and_accuracy_match_a_hand_computed_example():
    # Five answers. pos: truth 0,0,45,-45,0 answered 0,45,45,0,-45
    #   distances / 45: 0, 1, 0, 1, -1 -> accuracy 2/5, mu 1/5, sigma sqrt(((-.2)^2*2 +
    #   .8^2*2 + 1.2^2) / 4) = sqrt(2.8/4)
    # h: truth 1,1,0.5,0,0 answered 0.5,1,1,1,0 -> distances -1, 0, 1, 2, 0 (mu 0.4,
    #   deviations -1.4, -0.4, 0.6, 1.6, -0.4: squares sum to 5.2)
    # force: truth 1,1,0,0,1 answered 1,0,0,0,1 -> 0, -1, 0, 0, 0
    true = {"pos": [0, 0, 45, -45, 0], "dir_plus_pos": [0, 45, 90, -90, 0],
            "h": [1, 1, 0.5, 0, 0], "force": [1, 1, 0, 0, 1]}
    answer = {"pos": [0, 45, 45, 0, -45], "dir_plus_pos": [0, 45, 45, -45, -45],
              "h": [0.5, 1, 1, 1, 0], "force": [1, 0, 0, 0, 1]}
    s = score({k: np.array(v, float) for k, v in true.items()},
              {k: np.array(v, float) for k, v in answer.items()})
    assert normalised_distance("pos", answer["pos"], true["pos"]).tolist() == [0, 1, 0, 1, -1]
    assert s["pos"].accuracy == pytest.approx(0.4)
    assert s["pos"].mu == pytest.approx(0.2)
    assert s["pos"].sigma == pytest.approx(math.sqrt(2.8 / 4))
    assert s["dir_plus_pos"].accuracy == pytest.approx(0.4)  # 0, 0, -1, 1, -1
    assert s["dir_plus_pos"].mu == pytest.approx(-0.2)
    assert s["h"].accuracy == pytest.approx(0.4) and s["h"].mu == pytest.approx(0.4)
    assert s["h"].sigma == pytest.approx(math.sqrt(5.2 / 4))
    assert s["force"].accuracy == pytest.approx(0.8) and s["force"].mu == pytest.approx(-0.2)
    # confusion: rows truth, columns answer, over the parameter's choices
    assert s["force"].confusion.tolist() == [[2, 0], [1, 2]]
    assert s["h"].confusion.tolist() == [[1, 0, 1], [0, 0, 1], [0, 1, 1]]
    with pytest.raises(ValueError, match="not one of the choices"):
        score({k: np.array(v, float) for k, v in true.items()},
              {**{k: np.array(v, float) for k, v in answer.items()}, "h": np.full(5, 0.7)})


def test_train_and_test_seeds_never_overlap():
    for first, n in [(0, 1), (0, 5), (7, 3), (100, 20)]:
        train, test = split_seeds(first, n)
        assert len(train) == len(test) == n and not set(train) & set(test)
        assert min(train) == first
    with pytest.raises(UserError, match="--trials 0"):
        split_seeds(0, 0)


def test_a_trial_depends_on_its_seed_and_condition_only_and_stays_in_the_bounds():
    proto = Protocol()
    n = proto.nuisance
    grid = figure9_grid()
    presets = ImpactPresets(weak=100.0, strong=600.0)
    a = draw_trial(proto, 4, 17, grid[17], presets, 1.5)
    assert a == draw_trial(proto, 4, 17, grid[17], presets, 1.5)
    assert a != draw_trial(proto, 5, 17, grid[17], presets, 1.5)
    draws = [draw_trial(proto, s, i, c, presets, 1.5) for s in range(20)
             for i, c in enumerate(grid)]
    for t in draws:
        c = t.condition
        assert n.push_time[0] <= t.push_time <= n.push_time[1]
        assert abs(math.degrees(t.heading)) <= n.heading_deg
        assert max(map(abs, t.offset)) <= n.position
        assert abs(t.force / presets.magnitude(c.force) - 1) <= n.force_jitter
        assert abs(t.pos - c.pos) <= n.angle_jitter_deg
        assert abs(t.dir - c.dir) <= n.angle_jitter_deg
        assert abs(t.h - c.h) <= n.height_jitter and 0.0 <= t.h <= 1.5
    # the nuisance really varies: headings spread over the circle, push instants too
    headings = np.degrees([t.heading for t in draws])
    assert headings.min() < -150 and headings.max() > 150
    assert np.ptp([t.push_time for t in draws]) > 0.9


def test_a_part_of_the_grid_by_spec_and_clear_refusals():
    assert len(select_conditions(None)) == 54
    strong_chest = select_conditions("h=1.0,force=strong")
    assert len(strong_chest) == 9 and all(c.h == 1.0 and c.force == "strong"
                                          for c in strong_chest)
    assert len(select_conditions("pos=0, dir=-45")) == 6
    with pytest.raises(UserError, match="'size=3' is not one of"):
        select_conditions("size=3")
    with pytest.raises(UserError, match="h='high' is not a number"):
        select_conditions("h=high")
    with pytest.raises(UserError, match="no Figure 9 condition matches"):
        select_conditions("h=0.7")


def test_the_protocol_file_is_checked_with_file_and_key(tmp_path):
    p = tmp_path / "e.toml"
    p.write_text("[nuisance]\nforce_jitter = 2.0\n")
    with pytest.raises(ConfigError, match=r"e.toml: \[nuisance\] force_jitter = 2.0: must be"):
        load_protocol(p)
    p.write_text("[trials]\nwindoww = 3\n")
    with pytest.raises(ConfigError, match=r"\[trials\] windoww: unknown key"):
        load_protocol(p)
    p.write_text("[trials]\nwindow = 2.0\nrest_hold = 3.0\n")
    with pytest.raises(ConfigError, match=r"rest_hold = 3.0: must not exceed window"):
        load_protocol(p)
    p.write_text("[nuisance]\nposition = 2.0\n")
    with pytest.raises(ConfigError, match=r"position = 2.0: must be at most a quarter"):
        load_protocol(p)


def test_the_declared_protocol_is_that_of_configs_experiment_toml():
    shipped = load_protocol(None)
    assert replace(shipped, source="") == Protocol(source="")
    root = load_toml(CONFIG_DIR / "experiment.toml")
    assert set(root.data["trials"]) == set(file_keys(TrialSettings))
    assert set(root.data["nuisance"]) == set(file_keys(NuisanceSettings))
