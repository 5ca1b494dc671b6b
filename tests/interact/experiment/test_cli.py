"""`interact experiment impacts|report` as a user runs them, on a reduced grid."""

from __future__ import annotations

import csv
import json

import pytest

from interact.cli import main
from interact.experiment.design import figure9_grid
from interact.experiment.report import STUDY_COLUMNS


@pytest.fixture(scope="module")
def impacts_run(tmp_path_factory, short_protocol, capsys_module):
    out = tmp_path_factory.mktemp("impacts")
    args = ["experiment", "impacts", "--experiment", short_protocol.source, "--conditions",
            "pos=0,dir=0,h=1.0", "--trials", "1", "--workers", "1", "--trees", "20",
            "--out", str(out),
            "--json"]
    code = main(args)
    return code, capsys_module.readouterr(), out


@pytest.fixture(scope="module")
def capsys_module():
    """capsys for a module-scoped run: stdout and stderr of the code in between."""
    import contextlib
    import io

    class Capture:
        def __init__(self):
            self.out, self.err = io.StringIO(), io.StringIO()
            self._stack = contextlib.ExitStack()
            self._stack.enter_context(contextlib.redirect_stdout(self.out))
            self._stack.enter_context(contextlib.redirect_stderr(self.err))

        def readouterr(self):
            self._stack.close()
            return self.out.getvalue(), self.err.getvalue()

    return Capture()


def test_json_is_exactly_the_specified_object(impacts_run):
    code, (out, err), _ = impacts_run
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert len(lines) == 1
    doc = json.loads(lines[0])
    keys = ["pos", "dir_plus_pos", "h", "force"]
    assert list(doc) == ["conditions", "trials", "accuracy", "mu", "sigma", "patterns", "paper"]
    assert doc["conditions"] == 2 and doc["trials"] == 4
    for figure in ("accuracy", "mu", "sigma"):
        assert list(doc[figure]) == keys
    assert doc["paper"] == {"accuracy": {"pos": 0.73, "dir_plus_pos": 0.78, "h": 0.54,
                                         "force": 0.88}}
    assert doc["patterns"] >= 1 and 0.0 <= doc["accuracy"]["force"] <= 1.0


def test_out_gets_trials_tables_confusions_plots_sheet_and_report(impacts_run):
    _, _, out = impacts_run
    names = {p.name for p in out.iterdir()}
    assert {"trials.csv", "observer.csv", "table.csv", "table.png", "patterns.csv",
            "patterns.png", "report.md", "confusion_pos.csv", "confusion_dir_plus_pos.csv",
            "confusion_h.csv", "confusion_force.csv"} <= names
    with (out / "trials.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["split"], r["seed"]) for r in rows] == [("train", "0")] * 2 + [("test", "1")] * 2
    assert {r["condition"] for r in rows} == {str(i) for i, c in enumerate(figure9_grid())
                                              if (c.pos, c.dir, c.h) == (0, 0, 1.0)}
    report = (out / "report.md").read_text()
    assert "## Table 1" in report and "paper (6 people x 20 trials)" in report
    assert "## Motion patterns" in report and "\\|F\\|" in report


def test_report_merges_participants_beside_the_observer_and_the_paper(impacts_run, tmp_path,
                                                                     capsys):
    _, _, out = impacts_run
    people = tmp_path / "people"
    people.mkdir()
    for who, answers in (("a", ["1", "0.5"]), ("b", ["1", "1"])):
        with (people / f"study-{who}.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(STUDY_COLUMNS)
            for k, ans_h in enumerate(answers):
                w.writerow([who, k + 1, 5, 29, 0, 0, 1, "strong", 0, 0, ans_h, "strong", 0,
                            "3.2"])
    assert main(["experiment", "report", str(people), str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    sources = {s["source"]: s for s in doc["sources"]}
    assert set(sources) == {"paper (6 people x 20 trials)", "observer (test trials)",
                            "people (2 participants)"}
    assert sources["people (2 participants)"]["accuracy"]["h"] == 0.75
    assert sources["people (2 participants)"]["trials"] == 4
    assert (people / "merged_report.md").exists() and (people / "merged_table.png").exists()
    # a second report does not count its own output as a source
    assert main(["experiment", "report", str(people), "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["sources"]) == 2


@pytest.mark.parametrize("args, message", [
    (["impacts", "--trials", "0"], "--trials 0: must be at least 1"),
    (["impacts", "--workers", "0", "--conditions", "h=1.0,pos=0,dir=0,force=weak"],
     "--workers 0: must be at least 1"),
    (["impacts", "--conditions", "h=2"], "no Figure 9 condition matches"),
    (["impacts", "--experiment", "/nonexistent.toml"], "nonexistent.toml"),
    (["impacts", "--keyframes", "nope"], "nope: no such keyframe set file"),
    (["report", "/nonexistent-dir"], "/nonexistent-dir: no such file or folder"),
])
def test_bad_input_is_one_line_and_exit_2(args, message, capsys):
    assert main(["experiment", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_a_broken_study_csv_names_the_file_and_line(tmp_path, capsys):
    p = tmp_path / "study-x.csv"
    p.write_text(",".join(STUDY_COLUMNS) + "\nx,1,5,29,0,0,1,strong,0,0,1,medium,0,2.0\n")
    assert main(["experiment", "report", str(p)]) == 2
    assert f"{p}: line 2: force 'medium' is not weak or strong" in capsys.readouterr().err


def test_the_study_refuses_a_bad_participant_and_a_missing_display(tmp_path, capsys,
                                                                   monkeypatch):
    assert main(["experiment", "study", "--participant", "a/b", "--out", str(tmp_path)]) == 2
    assert "--participant 'a/b': use letters" in capsys.readouterr().err
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["experiment", "study", "--out", str(tmp_path)]) == 2
    assert "experiment study needs a window" in capsys.readouterr().err
