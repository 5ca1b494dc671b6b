"""``--keyframes``: the experiment's characters posed by another set, which is what the
observer sees (and the contact sheet and the study draw), on the same physics."""

from __future__ import annotations

import numpy as np

from interact.cli import main
from interact.experiment.design import figure9_grid
from interact.experiment.trials import run_batch, run_trials, trial_specs
from render.snapshot import KeyframePoser, Snapshot
from sim.keyframes import resolve_set
from sim.state import BEHAVIOR_NAMES, STATE_NAMES


def test_the_observer_sees_the_set_it_is_given(cfg, short_protocol, few_conditions):
    """Over worker processes too: the same rigid-body motion, the cartoon set's joints,
    exactly as the renderer draws them with that set."""
    batches = trial_specs(cfg, short_protocol, [3, 4], few_conditions[:1], figure9_grid())
    cartoon = run_trials(cfg, short_protocol, batches, workers=2, keyframes="cartoon")
    paper = run_batch(cfg, short_protocol, batches[0])[0]
    seen = cartoon[0]
    assert seen.spec == paper.spec and seen.seen.keyframes == "cartoon"
    assert paper.seen.keyframes is None
    np.testing.assert_array_equal(seen.hidden.r, paper.hidden.r)
    np.testing.assert_array_equal(seen.hidden.state, paper.hidden.state)
    apart = np.linalg.norm(seen.seen.joints - paper.seen.joints, axis=-1)
    assert apart.max() > 0.1  # another style: limbs elsewhere by more than 10 cm
    h, poser = seen.hidden, KeyframePoser("cartoon")
    for i in range(len(h.t)):
        drawn = poser(Snapshot(t=float(h.t[i]), r=h.r[i:i + 1], quat=h.quat[i:i + 1],
                               rdot=h.rdot[i:i + 1], theta=h.theta[i:i + 1],
                               state=[STATE_NAMES[h.state[i]]],
                               behavior=[BEHAVIOR_NAMES[h.behavior[i]]],
                               force=h.force[i:i + 1], point=h.point[i:i + 1]))
        assert np.abs(drawn.joints()[0, :, :3, 3] - seen.seen.joints[i]).max() < 1e-4


def test_experiment_impacts_keyframes_runs_the_evaluation_on_that_set(short_protocol, tmp_path,
                                                                       capsys):
    out = tmp_path / "cartoon"
    assert main(["experiment", "impacts", "--keyframes", "cartoon", "--experiment",
                 short_protocol.source, "--conditions", "pos=0,dir=0,h=1.0,force=strong",
                 "--trials", "1", "--workers", "1", "--trees", "10", "--quiet", "--no-sheet",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    cartoon = resolve_set("cartoon")
    assert f"posed by {cartoon}" in printed.splitlines()[0]
    assert f"keyframes {cartoon}" in (out / "report.md").read_text()
