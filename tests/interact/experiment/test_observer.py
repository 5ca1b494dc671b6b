"""The automated observer: it reads only what a viewer sees, finds its bearings like one,
and learns the pushes from training seeds to name them on other seeds."""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np

from interact.experiment.design import figure9_grid
from interact.experiment.observer import Observer, clip_features, features, score, truth
from interact.experiment.trials import run_trials, trial_specs


def test_the_features_ignore_every_hidden_field(small_batch):
    before = features(small_batch)
    rng = np.random.default_rng(0)
    grid = figure9_grid()
    scrambled = []
    for rec in small_batch:
        other = copy.deepcopy(rec)
        h = other.hidden
        for name in ("r", "quat", "rdot", "theta"):
            setattr(h, name, rng.normal(size=getattr(h, name).shape))
        h.state = rng.integers(0, 4, size=h.state.shape).astype(np.int8)
        h.behavior = 1 - h.behavior
        h.animation = rng.integers(-1, 12, size=h.animation.shape).astype(np.int8)
        h.t = h.t[::-1].copy()
        other.spec = replace(rec.spec, condition=grid[int(rng.integers(54))], push_time=9.0,
                             force=1.0, pos=0.0, dir=0.0, h=0.7, heading=2.0)
        other.rest_after = 123.0
        scrambled.append(other)
    assert np.array_equal(features(scrambled), before)


def test_where_the_character_stood_and_faced_does_not_change_what_it_sees(small_batch):
    seen = small_batch[2].seen
    turned = copy.deepcopy(seen)
    a = math.radians(130.0)
    c, s = math.cos(a), math.sin(a)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    turned.joints = (seen.joints.astype(float) @ rot.T + [4.0, 0.0, -7.0]).astype(np.float32)
    assert np.allclose(clip_features(turned), clip_features(seen), atol=1e-3)
    # ... but the motion itself does: another trial gives other features
    assert not np.allclose(clip_features(small_batch[0].seen), clip_features(seen), atol=0.1)


def test_trained_on_some_seeds_it_names_the_pushes_of_others(cfg, short_protocol,
                                                             few_conditions, small_batch):
    grid = figure9_grid()
    train = run_trials(cfg, short_protocol,
                       trial_specs(cfg, short_protocol, [0, 1], few_conditions, grid))
    assert {r.spec.seed for r in train}.isdisjoint({r.spec.seed for r in small_batch})
    observer = Observer(seed=0, trees=60).fit(features(train), [r.spec.condition for r in train])
    answers = observer.predict(features(small_batch))
    s = score(truth([r.spec.condition for r in small_batch]), answers)
    assert s["force"].accuracy == 1.0  # a knock-down and a nudge do not look alike
    assert s["h"].accuracy >= 0.75
    for key, values in answers.items():  # always one of the parameter's choices
        choices = {c.value(key) for c in grid}
        assert set(values.tolist()) <= choices
