"""``interact keyframes sheet`` and ``plot``: the set at a glance, as pose thumbnails and as
Figure 8 with a reaction's path through Q."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from interact.cli import main
from interact.trajectories import load_trajectory
from render import keyframe_sheet as ks
from render.keyframe_plot import q_path
from sim.keyframes import load_keyframe_set


@pytest.fixture(scope="module")
def push_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("q") / "push.csv"
    assert main(["simulate", "--duration", "2.5", "--impact",
                 "at=0.2,force=strong,h=1.0,pos=0,dir=0", "--out", str(path)]) == 0
    return path


def _shirt(tile: np.ndarray) -> tuple[int, int]:
    """(height, width) in pixels of the red shirt's bounding box in a thumbnail (eroded,
    so the floor's thin red axis line does not count)."""
    r, g, b = (tile[..., k].astype(int) for k in range(3))
    red = (r > 140) & (g < 90) & (b < 90)
    core = red.copy()
    for dy in range(-1, 2):
        for dx in range(-1, 2):
            core &= np.roll(np.roll(red, dy, 0), dx, 1)
    ys, xs = np.nonzero(core)
    assert len(ys) > 10, "no character in the thumbnail"
    return ys.max() - ys.min() + 1, xs.max() - xs.min() + 1


def test_the_sheet_shows_every_keyframe_posed_row_by_animation(tmp_path, capsys):
    out = tmp_path / "sheet.png"
    assert main(["keyframes", "sheet", "--keyframes", "keyframes/paper.toml", "--out",
                 str(out)]) == 0
    assert "57 keyframes of 12 animations" in capsys.readouterr().out
    kset = load_keyframe_set()
    img = np.asarray(Image.open(out).convert("RGB"))
    cols = max(len(a.keys) for a in kset.animations)  # the walk's 8
    rows = len(kset.animations)
    assert img.shape == (2 * ks.GROUP_H + rows * (ks.TILE[1] + ks.LABEL_H),
                         ks.HEADER_W + cols * ks.TILE[0], 3)

    def tile(row: int, col: int) -> np.ndarray:
        groups = 1 + (row >= sum(a.b == 0 for a in kset.animations))
        y = groups * ks.GROUP_H + row * (ks.TILE[1] + ks.LABEL_H)
        x = ks.HEADER_W + col * ks.TILE[0]
        return img[y:y + ks.TILE[1], x:x + ks.TILE[0]]

    names = [a.name for a in kset.animations]  # behaviour 0 first, as in the file
    for row, a in enumerate(kset.animations):
        for col in range(len(a.keys)):
            _shirt(tile(row, col))  # a character in every thumbnail
        if len(a.keys) < cols:  # and nothing where a row has no keyframe
            assert (tile(row, cols - 1) == ks.BACKGROUND).all()
    standing = _shirt(tile(names.index("walk"), 0))
    lying = _shirt(tile(names.index("fall_forward"), 3))  # theta_z = 90: face down
    assert standing[0] > 1.3 * standing[1] and lying[1] > 1.3 * lying[0]


def test_the_plot_draws_the_set_and_a_reactions_path_through_q(tmp_path, push_csv):
    bare, path = tmp_path / "q.png", tmp_path / "q_path.png"
    assert main(["keyframes", "plot", "--set", "keyframes/paper.toml", "--out",
                 str(bare)]) == 0
    assert main(["keyframes", "plot", "--trajectory", str(push_csv), "--out", str(path)]) == 0
    a = np.asarray(Image.open(bare).convert("RGB")).astype(int)
    b = np.asarray(Image.open(path).convert("RGB")).astype(int)
    assert a.shape == b.shape == (round(4.6 * 2 * 110), round(5.2 * 2 * 110), 3)
    assert len(np.unique(a.reshape(-1, 3), axis=0)) > 50  # lines, markers, labels
    assert (np.abs(a - b).sum(axis=2) > 60).sum() > 2000  # the path is drawn over it


def test_the_path_through_q_is_the_correspondence_functions(push_csv):
    kset = load_keyframe_set()
    traj = load_trajectory(push_csv)
    q, b = q_path(kset, traj)
    tz, dz = kset.dim("theta_z"), kset.dim("d_z")
    np.testing.assert_allclose(q[:, 0, tz], traj.theta[:, 0, 2])  # Θ = θ (identity)
    assert q[:, 0, tz].min() < np.radians(-60)  # the push throws it on its back
    back = -float(np.trapezoid(traj.rdot[:, 0, 2], traj.t))  # metres walked backward
    assert back > 0.2
    assert q[-1, 0, dz] == pytest.approx((-back / kset.stride_front) % 1.0, abs=0.02)
    assert set(b[:, 0]) <= {0, 1}
