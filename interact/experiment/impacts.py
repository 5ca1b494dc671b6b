"""``interact experiment impacts`` as a function: trials, the observer, its score, patterns."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from common.progress import Progress
from interact.experiment import observer as obs
from interact.experiment.design import Condition, Protocol, figure9_grid, split_seeds
from interact.experiment.patterns import Pattern, PatternGroup, group_patterns, pattern_of
from interact.experiment.trials import TrialRecord, run_trials, trial_specs
from sim.config import SimConfig
from sim.keyframes import load_keyframe_set


@dataclass
class ImpactsResult:
    cfg: SimConfig
    protocol: Protocol
    conditions: tuple[Condition, ...]
    train_seeds: tuple[int, ...]
    test_seeds: tuple[int, ...]
    train: list[TrialRecord]
    test: list[TrialRecord]
    predicted: dict[str, np.ndarray]  # the observer's answers for the test trials
    scores: dict[str, obs.Score]
    patterns: list[Pattern]  # per trial, train then test
    groups: list[PatternGroup]  # indices into train + test
    keyframes: str | None = None  # the keyframe set the observer saw (None: the shipped one)

    @property
    def records(self) -> list[TrialRecord]:
        return self.train + self.test

    @property
    def truth(self) -> dict[str, np.ndarray]:
        return obs.truth([r.spec.condition for r in self.test])


def run_impacts(cfg: SimConfig, protocol: Protocol, conditions: Sequence[Condition],
                per_split: int = 5, first_seed: int = 0, workers: int = 1,
                cluster: str | None = None, quiet: bool = False, trees: int = obs.TREES,
                keyframes: str | None = None) -> ImpactsResult:
    """Run ``per_split`` trials of each condition for training and as many for testing,
    seen through the keyframe set ``keyframes`` (default: the shipped one), train the
    observer, test it, and find the motion patterns (by that set's animations)."""
    train_seeds, test_seeds = split_seeds(first_seed, per_split)
    grid = figure9_grid()
    batches = trial_specs(cfg, protocol, train_seeds + test_seeds, conditions, grid)
    total = sum(len(b) for b in batches)
    with Progress(total, "experiment impacts", unit="trials", quiet=quiet) as bar:
        records = run_trials(cfg, protocol, batches, workers, cluster, on_batch=bar.update,
                             keyframes=keyframes)
    train = [r for r in records if r.spec.seed in train_seeds]
    test = [r for r in records if r.spec.seed in test_seeds]
    observer = obs.Observer(seed=first_seed, jobs=workers, trees=trees)
    observer.fit(obs.features(train), [r.spec.condition for r in train])
    predicted = observer.predict(obs.features(test))
    scores = obs.score(obs.truth([r.spec.condition for r in test]), predicted)
    names = [a.name for a in load_keyframe_set(keyframes).animations]
    everything = train + test
    patterns = [pattern_of(r.hidden.t, r.hidden.state, r.hidden.animation, r.hidden.theta,
                           r.spec.push_time, r.seen.fps, names) for r in everything]
    groups = group_patterns(patterns, [r.spec.index for r in everything])
    return ImpactsResult(cfg, protocol, tuple(conditions), train_seeds, test_seeds, train, test,
                         predicted, scores, patterns, groups, keyframes)
