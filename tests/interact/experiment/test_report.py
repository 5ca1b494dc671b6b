"""The report's reading of the confusions: which pushes are physically the same, where the
errors concentrate, and what a viewer sees of a trial."""

from __future__ import annotations

import numpy as np

from interact.experiment.design import figure9_grid
from interact.experiment.report import confusions, describe, findings, same_push


def by_label(label):
    return next(c for c in figure9_grid() if c.label == label)


def test_the_same_push_is_the_same_point_and_force(cfg):
    # At h = 0 the point is on the feet's outline (issue 17), so θpos moves it there too:
    # the same absolute direction from two azimuths is another push at every height.
    a = by_label("pos=-45 dir=+0 h=0.0 weak")
    assert same_push(cfg, a, by_label("pos=-45 dir=+0 h=0.0 weak"))
    assert not same_push(cfg, a, by_label("pos=+0 dir=-45 h=0.0 weak"))
    assert not same_push(cfg, by_label("pos=-45 dir=+0 h=1.0 weak"),
                         by_label("pos=+0 dir=-45 h=1.0 weak"))
    assert not same_push(cfg, by_label("pos=-45 dir=+0 h=0.0 weak"),
                         by_label("pos=-45 dir=+0 h=0.0 strong"))


def test_findings_and_confusions_name_the_confused_conditions(cfg):
    a, b = by_label("pos=-45 dir=+0 h=0.0 weak"), by_label("pos=+0 dir=-45 h=0.0 weak")
    c = by_label("pos=+0 dir=+0 h=1.0 strong")
    conditions = [a, a, a, b, c, c]
    # the observer takes two of the three a's for b; everything else is right
    taken = [b, b, a, b, c, c]
    predicted = {k: np.array([t.value(k) for t in taken]) for k in
                 ("pos", "dir_plus_pos", "h", "force")}
    lines = findings(cfg, conditions, predicted)
    assert lines[0] == ("θpos: 2 of 6 wrong — 100% at h=0.0 (which is 67% of the trials); "
                        "100% at weak (which is 67% of the trials).")
    assert lines[1] == "θdir+θpos: no errors."
    (m,) = confusions(conditions, predicted)
    assert (m.true, m.taken_for, m.count, m.of, m.wrong) == (a, b.label, 2, 3, ["θpos"])


def test_a_viewer_sees_the_feet_move_back_and_the_character_stay_up(small_batch):
    weak = describe(small_batch[1].seen)  # a weak push to the chest
    assert weak["fell"] == 0.0 and weak["lean"] < 20.0
    assert weak["step_z"] < -0.01 and abs(weak["turn"]) < 10.0
    strong = describe(small_batch[0].seen)
    assert strong["fell"] == 1.0 and strong["lean"] > 45.0
