"""Trials: many characters in one world that never touch, batches over processes, and what
is kept of each (the viewer's joints, apart from the hidden state)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from interact.experiment.design import figure9_grid
from interact.experiment.observer import viewer_axes
from interact.experiment.trials import run_batch, run_trials, trial_specs
from render.snapshot import KeyframePoser, Snapshot
from sim.state import BEHAVIOR_NAMES, STATE_NAMES


def test_each_character_reacts_only_to_its_own_push(cfg, short_protocol, small_batch):
    # the same trial alone in its own world moves exactly as it did beside the others
    alone = run_batch(cfg, short_protocol, [small_batch[2].spec])[0]
    together = small_batch[2]
    assert alone.seen.joints.shape == together.seen.joints.shape
    slot = together.hidden.r[0] - alone.hidden.r[0]  # it stood elsewhere on the grid
    assert np.abs(together.seen.joints - alone.seen.joints - slot).max() < 1e-3


def test_characters_stand_where_and_as_the_nuisance_model_put_them(small_batch):
    for rec in small_batch:
        origin, axes = viewer_axes(rec.seen.joints[0].astype(float), rec.seen.joint_names)
        psi = -rec.spec.heading
        assert np.allclose(axes[2], [math.sin(psi), 0.0, math.cos(psi)], atol=1e-3)
        assert np.allclose(rec.hidden.theta[0], [0.0, rec.spec.heading, 0.0], atol=1e-3)
    # grid slots spacing apart, plus the drawn offsets
    xz = np.array([rec.hidden.r[0, [0, 2]] - rec.spec.offset for rec in small_batch])
    gaps = np.linalg.norm(xz[:, None] - xz[None], axis=-1)[np.triu_indices(len(xz), 1)]
    assert gaps.min() == pytest.approx(6.0, abs=1e-3)


def test_a_trial_is_watched_from_before_the_push_until_it_has_rested(cfg, short_protocol,
                                                                    small_batch):
    strong, weak = small_batch[0], small_batch[1]
    for rec in small_batch:
        h = rec.hidden
        assert h.t[0] == 0.0 and np.allclose(np.diff(h.t), 1 / 30, atol=1e-3)
        assert len(rec.seen.joints) == len(h.t)
        deadline = rec.spec.push_time + cfg.impacts.duration + short_protocol.trials.window
        assert h.t[-1] < deadline + 1 / 30  # the first frame past the window is the last
    # the weak push: upright and still soon after, so it ends at rest well before the window
    assert weak.rest_after is not None and weak.hidden.t[-1] < weak.spec.push_time + 2.0
    assert STATE_NAMES[weak.hidden.state[-1]] == "upright"
    # the strong push to the chest knocks it down: the 2.5 s window ends it, not at rest
    assert "falling" in {STATE_NAMES[s] for s in strong.hidden.state}
    assert strong.rest_after is None


def test_the_viewers_joints_are_what_the_renderer_draws(small_batch):
    for rec in small_batch[:2]:
        h = rec.hidden
        poser = KeyframePoser()
        for i in range(len(h.t)):
            snap = Snapshot(t=float(h.t[i]), r=h.r[i:i + 1], quat=h.quat[i:i + 1],
                            rdot=h.rdot[i:i + 1], theta=h.theta[i:i + 1],
                            state=[STATE_NAMES[h.state[i]]],
                            behavior=[BEHAVIOR_NAMES[h.behavior[i]]],
                            force=h.force[i:i + 1], point=h.point[i:i + 1])
            drawn = poser(snap).joints()[0, :, :3, 3]  # the joints the renderer draws
            assert np.abs(drawn - rec.seen.joints[i]).max() < 1e-4


def test_a_process_pool_runs_the_same_trials_sorted(cfg, short_protocol, few_conditions):
    grid = figure9_grid()
    batches = trial_specs(cfg, short_protocol, [3, 2], few_conditions[1:2], grid)
    done = []
    records = run_trials(cfg, short_protocol, batches, workers=2, on_batch=done.append)
    assert done == [1, 1]
    assert [(r.spec.seed, r.spec.index) for r in records] == [(2, 28), (3, 28)]
    # a trial comes out of another process exactly as it does here
    here = run_batch(cfg, short_protocol, batches[1])[0]
    assert records[0].spec == here.spec
    assert np.array_equal(records[0].seen.joints, here.seen.joints)
    assert np.array_equal(records[0].hidden.state, here.hidden.state)


def test_a_dask_cluster_runs_the_same_trials(cfg, short_protocol, few_conditions):
    distributed = pytest.importorskip("distributed")  # the optional 'cluster' extra
    grid = figure9_grid()
    batches = trial_specs(cfg, short_protocol, [4], few_conditions[1:2], grid)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        records = run_trials(cfg, short_protocol, batches, cluster=cluster.scheduler_address)
    here = run_batch(cfg, short_protocol, batches[0])
    assert [r.spec for r in records] == [r.spec for r in here]
    assert np.array_equal(records[0].seen.joints, here[0].seen.joints)


def test_an_unreachable_cluster_is_one_clear_line(cfg, short_protocol, few_conditions,
                                                  monkeypatch):
    pytest.importorskip("distributed")
    from common.errors import UserError
    from interact.experiment import trials

    monkeypatch.setattr(trials, "CONNECT_TIMEOUT_S", 1.0)
    batches = trial_specs(cfg, short_protocol, [4], few_conditions[1:2], figure9_grid())
    with pytest.raises(UserError, match="--cluster tcp://127.0.0.1:9: cannot reach"):
        run_trials(cfg, short_protocol, batches, cluster="tcp://127.0.0.1:9")
