"""The shipped second style (configs/keyframes/cartoon.toml): the paper set's structure with
other poses, selectable by name."""

from __future__ import annotations

import numpy as np
import pytest

from common import rotations as rot
from interact.cli import main
from sim.keyframes import load_keyframe_set, shipped_sets


def test_cartoon_has_the_papers_structure_and_other_poses():
    assert {"paper", "cartoon"} <= set(shipped_sets())
    paper, cartoon = load_keyframe_set("paper"), load_keyframe_set("cartoon")
    assert [d.name for d in cartoon.dims] == [d.name for d in paper.dims]
    assert cartoon.behaviors == paper.behaviors
    assert len(cartoon.animations) == 12 and len(cartoon.keyframes) == 57
    for a, b in zip(paper.animations, cartoon.animations, strict=True):
        assert (a.name, a.b, a.along) == (b.name, b.b, b.along)
        np.testing.assert_allclose([k.coords for k in a.keys], [k.coords for k in b.keys])
    diff = {a.name: np.degrees(rot.angle_between(np.array([k.quats for k in a.keys]),
                                                 np.array([k.quats for k in b.keys]))).max()
            for a, b in zip(paper.animations, cartoon.animations, strict=True)}
    assert min(diff.values()) > 5 and diff["fall_backward"] > 90  # every line restyled


@pytest.mark.parametrize("name", ["cartoon", "keyframes/cartoon.toml"])
def test_a_shipped_set_is_chosen_by_name(name, capsys):
    assert main(["keyframes", "list", "--keyframes", name]) == 0
    assert "cartoon.toml: 12 animations, 57 keyframes" in capsys.readouterr().out


def test_an_unknown_set_names_the_shipped_ones(capsys):
    assert main(["keyframes", "list", "--keyframes", "nope"]) == 2
    assert "nope: no such keyframe set file (shipped sets: cartoon, paper)" in \
        capsys.readouterr().err
