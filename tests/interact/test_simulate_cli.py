"""``interact simulate``: the CSV it writes, determinism, and one-line refusals."""

from __future__ import annotations

import csv

import pytest

from interact.cli import main
from sim.trajectory import COLUMNS


def run_cli(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_csv_columns_rate_and_determinism(tmp_path, capsys):
    paths = [tmp_path / "a.csv", tmp_path / "b.csv"]
    for p in paths:
        code, _, _ = run_cli(["simulate", "--characters", "3", "--duration", "1.0",
                              "--impact", "at=0.2,force=strong,h=1.0,id=1", "--out", str(p)],
                             capsys)
        assert code == 0
    assert paths[0].read_bytes() == paths[1].read_bytes()
    rows = list(csv.DictReader(paths[0].open()))
    assert list(rows[0]) == COLUMNS
    assert len(rows) == 3 * 101  # 100 Hz over 1 s, plus t = 0, for each of 3 characters
    starts = [r for r in rows if float(r["t"]) == 0.0]
    assert [(float(r["x"]), float(r["z"])) for r in starts] == [(0, 0), (2, 0), (0, 2)]
    assert {r["state"] for r in rows} <= {"upright", "falling", "fallen", "standing_up"}
    pushed = [r for r in rows if r["id"] == "1" and 0.2 < float(r["t"]) < 0.3]
    assert all(float(r["fz"]) == pytest.approx(-600.0) for r in pushed)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--impact", "at=1,forc=100,h=1"], "unknown key 'forc'"),
        (["--impact", "at=1,force=100,h=1,duration=-0.1"], "duration=-0.1 must be > 0"),
        (["--impact", "at=1,force=100,h=2.5"], "h=2.5 is outside the body"),
        (["--impact", "at=1,force=100,h=1,id=4"], "id=4 is not a character"),
        (["--impact", "at=1,force=huge,h=1"], "force='huge' is not a number"),
        (["--duration", "-1"], "--duration -1: must be > 0"),
    ],
)
def test_bad_input_is_one_line(args, message, capsys):
    code, _, err = run_cli(["simulate", *args], capsys)
    assert code == 2
    assert err.count("\n") == 1 and message in err and "Traceback" not in err


def test_malformed_config_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[character]\nmass = -3\n")
    code, _, err = run_cli(["simulate", "--config", str(bad)], capsys)
    assert code == 2 and err.count("\n") == 1
    assert f"{bad}: [character] mass = -3: must be > 0" in err
    bad.write_text("[controller]\ntrunk_kp = 1\nfoo = 2\n")
    code, _, err = run_cli(["simulate", "--config", str(bad)], capsys)
    assert code == 2 and "[controller] foo: unknown key" in err
    bad.write_text("[world\n")
    code, _, err = run_cli(["simulate", "--config", str(bad)], capsys)
    assert code == 2 and "not valid TOML" in err and "line 1" in err
