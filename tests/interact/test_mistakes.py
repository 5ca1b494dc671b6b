"""Ordinary mistakes: each is one clear line on stderr and exit code 2, never a traceback, a
hang or a silently wrong file (issue 12, "Tracebacks on ordinary mistakes"). One case per
item of the issue, reproducing it exactly as the issue found it."""

from __future__ import annotations

import os
import resource
import subprocess
import sys

import pytest

from common.configfile import CONFIG_DIR
from interact.cli import main
from sim.trajectory import POSITION_LIMIT


@pytest.fixture
def here(tmp_path, monkeypatch):
    """Run in ``tmp_path`` without a display (no window opens), with a short trajectory CSV
    ``t.csv``, its header alone ``header.csv`` and a force log ``f.csv``."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["simulate", "--duration", "0.3", "--out", "t.csv"]) == 0
    lines = (tmp_path / "t.csv").read_text().splitlines(keepends=True)
    (tmp_path / "header.csv").write_text(lines[0])
    (tmp_path / "f.csv").write_text("t,fx,fy,fz\n0,0,0,1\n")
    return tmp_path


def one_line_error(capsys, argv: list[str], *expected: str) -> str:
    """``interact ARGV`` exits 2 with exactly one stderr line containing ``expected``."""
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("interact: error: "), err
    for text in expected:
        assert text in lines[0], lines[0]
    return lines[0]


def _with_cell(path, row: int, column: str, value: str, out) -> None:
    """A copy of trajectory CSV ``path`` with one cell replaced (``row`` 0 = first data row)."""
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[row + 1].split(",")
    cells[header.index(column)] = value
    lines[row + 1] = ",".join(cells)
    out.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("argv, expected", [
    (["simulate", "--duration", "inf"], "--duration inf: must be finite"),
    (["run", "--headless", "--sim-clock", "--duration", "inf", "--device", "mock://constant"],
     "--duration inf: must be finite"),
    (["demo", "--headless", "--no-video", "--duration", "nan"], "--duration nan: must be finite"),
    (["pose", "--at", ""], '--at "": give key=value pairs'),
    (["pose", "--trajectory", "header.csv", "--out", "p.csv"],
     "header.csv: no rows after the header"),
    (["render", "t.csv", "--out", "/proc/x.mp4", "--samples", "0", "--size", "64x48"],
     "/proc/x.mp4: cannot write"),
    (["run", "--headless", "--video", "/proc/x.mp4", "--duration", "1",
      "--device", "mock://constant"], "/proc/x.mp4: cannot write"),
    (["render", "t.csv", "--out", "x.txt", "--samples", "0", "--size", "64x48"],
     "x.txt: not a video"),
    (["emulate", "bota", "--link", "/tmp"], "--link /tmp: exists and is not an emulator's"),
    (["emulate", "optoforce", "-o", "axes=7"], "axes=7: must be one of 3, 6"),
    (["emulate", "ati-netft", "--port", "99999"], "--port 99999: must be <= 65535"),
    (["devices", "read", "ati-netft://127.0.0.1:99999", "--count", "1"],
     "port 99999: must be 1 to 65535"),
    (["emulate", "bota", "--rate", "0"], "--rate 0: must be > 0"),
    (["emulate", "bota", "--rate", "-1"], "--rate -1: must be > 0"),
    (["emulate", "bota", "--rate", "nan"], "--rate nan: must be finite"),
    (["devices", "read", "mock://sine?rate=nan", "--count", "1"], "rate=nan: must be finite"),
    (["run", "--headless", "--sim-clock", "--duration", "0.1",
      "--device", "mock://constant#h=99"], "route h=99: outside the body (0 to 1.5 m"),
    (["replay", "f.csv", "--duration", "inf"], "--duration inf: must be finite"),
    (["replay", "f.csv", "--tail", "inf"], "--tail inf: must be finite"),
    (["replay", "f.csv", "--speed", "1e300"], "--speed 1e+300: must be <= 1000"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_an_ordinary_mistake_is_one_line(here, capsys, argv, expected):
    one_line_error(capsys, argv, expected)
    assert not (here / "x.txt").exists()  # render --out x.txt made a folder before


def test_inertia_no_rigid_body_has_is_refused_before_mujoco(here, capsys):
    """MuJoCo's "inertia must satisfy A + B >= C" was a ValueError traceback."""
    text = here / "inertia.toml"
    src = (CONFIG_DIR / "paper.toml").read_text()
    assert "inertia = [10.0, 10.0, 10.0]" in src
    text.write_text(src.replace("inertia = [10.0, 10.0, 10.0]", "inertia = [1, 1, 100]"))
    one_line_error(capsys, ["simulate", "--config", str(text), "--duration", "0.1"],
                   "[character] inertia = [1, 1, 100]: no rigid body has these moments")


def test_emulate_link_never_replaces_a_file_that_is_not_its_own(here, capsys):
    """``emulate line --link notes.txt`` replaced the file by a symlink and deleted it on
    exit; the link of an emulator that was killed may still be replaced."""
    notes = here / "notes.txt"
    notes.write_text("my notes\n")
    one_line_error(capsys, ["emulate", "line", "--link", "notes.txt"],
                   "--link notes.txt: exists and is not an emulator's pty link")
    assert notes.read_text() == "my notes\n"
    other = here / "other"
    other.symlink_to(notes)
    one_line_error(capsys, ["emulate", "line", "--link", "other"], "not an emulator's")
    assert other.is_symlink() and notes.read_text() == "my notes\n"
    stale = here / "ttyOLD"
    stale.symlink_to("/dev/pts/999")  # left by a killed emulator
    assert main(["emulate", "line", "--link", "ttyOLD", "--seconds", "0.2"]) == 0
    assert not os.path.lexists(stale)  # ours again, removed on exit


def test_negative_force_range_in_a_device_file_is_refused(here, capsys):
    """A negative range made every sample invalid, silently."""
    (here / "dev.toml").write_text('url = "mock://constant"\n[spec]\n'
                                   'force_range = [-100, 100, 100]\n')
    one_line_error(capsys, ["devices", "read", "dev.toml", "--count", "1"],
                   "dev.toml: [spec] force_range = [-100, 100, 100]: each axis's range must "
                   "be > 0")


@pytest.mark.parametrize("cell, why", [
    ("nan", "'nan' is not finite"),
    ("1e30", f"'1e30' is beyond {POSITION_LIMIT:g} m from the origin"),
    ("1_0", "'1_0' is not a number"),  # float("1_0") is 10
])
@pytest.mark.parametrize("command", ["pose", "render", "plot"])
def test_a_trajectory_with_a_broken_position_is_refused_with_its_line(here, capsys, command,
                                                                      cell, why):
    """plot, render and pose drew NaN / 1e30 positions (and read ``1_0`` as 10)."""
    _with_cell(here / "t.csv", 2, "x", cell, here / "bad.csv")
    out = {"pose": "p.csv", "render": "b.mp4", "plot": "b.png"}[command]
    argv = {"pose": ["pose", "--trajectory", "bad.csv", "--out", out],
            "render": ["render", "bad.csv", "--out", out, "--samples", "0", "--size", "64x48"],
            "plot": ["plot", "bad.csv", "--out", out]}[command]
    one_line_error(capsys, argv, f"bad.csv: line 4: column x: {why}")
    assert not (here / out).exists()


def test_a_trajectory_with_a_column_twice_is_refused(here, capsys):
    lines = (here / "t.csv").read_text().splitlines()
    (here / "twice.csv").write_text("\n".join([lines[0] + ",fz"] + [
        ln + ",0" for ln in lines[1:]]) + "\n")
    one_line_error(capsys, ["pose", "--trajectory", "twice.csv", "--out", "p.csv"],
                   "twice.csv: line 1: column 'fz' appears more than once")


def _fill_disk_at(limit_bytes: int):
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return limit


def test_simulate_out_on_a_full_disk_keeps_the_previous_file_whole(here):
    """``simulate --out`` on a full disk left the CSV cut mid-line; now the output appears
    whole or not at all, and a file that was there is untouched (RLIMIT_FSIZE stands in for
    the full disk: a write past it fails with EFBIG, as ENOSPC would)."""
    before = (here / "t.csv").read_bytes()
    r = subprocess.run([sys.executable, "-m", "interact", "simulate", "--duration", "5",
                        "--out", "t.csv"], cwd=here, capture_output=True, text=True,
                       timeout=120, preexec_fn=_fill_disk_at(20_000))
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [
        "interact: error: --out t.csv: cannot write: File too large; nothing was written there"]
    assert (here / "t.csv").read_bytes() == before
    assert sorted(p.name for p in here.iterdir()) == ["f.csv", "header.csv", "t.csv"]


@pytest.mark.parametrize("url, expected", [
    ("mock://impacts?file=/dev/zero", "/dev/zero: cannot read: larger than 16 MiB"),
    ("falcon://0?emulate=1&firmware=/dev/zero", "firmware file /dev/zero: larger than 1 MiB"),
    ("spacemouse://?emulate=/dev/zero", "capture file: larger than 64 MiB"),
])
def test_files_a_device_url_names_are_read_with_a_size_bound(here, capsys, url, expected):
    """``file=/dev/zero`` grew ~800 MB/s and ignored Ctrl-C; the emulators' firmware and
    capture files reached 1.8 GB in 4 s."""
    one_line_error(capsys, ["devices", "read", url, "--count", "1"], expected)


@pytest.mark.parametrize("log, expected", [
    ("t,fx,fy,fz\n0,0,0,1_0\n", "line 2: column fz: '1_0' is not a number"),  # was 10 N
    ("t,fx,fy,fz,fz\n0,0,0,1,2\n", "line 1: column 'fz' appears more than once"),
])
def test_a_force_log_cell_or_column_that_is_not_what_it_seems_is_refused(here, capsys, log,
                                                                          expected):
    (here / "log.csv").write_text(log)
    one_line_error(capsys, ["replay", "log.csv", "--as-fast-as-possible", "--headless"],
                   f"log.csv: {expected}")


def test_replay_out_on_a_full_disk_keeps_the_previous_file_whole(here):
    """``replay --out`` on a full disk left the CSV cut mid-line: now the session stops with
    one line (exit 2) and the file that was there is untouched."""
    (here / "log.csv").write_text("t,fx,fy,fz\n0,0,0,0\n0.5,0,0,-20\n0.6,0,0,0\n")
    before = (here / "t.csv").read_bytes()
    r = subprocess.run([sys.executable, "-m", "interact", "replay", "log.csv",
                        "--as-fast-as-possible", "--headless", "--quiet", "--tail", "30",
                        "--out", "t.csv"], cwd=here, capture_output=True, text=True,
                       timeout=300, preexec_fn=_fill_disk_at(20_000))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--out t.csv: cannot write: File too large" in lines[0]
    assert (here / "t.csv").read_bytes() == before
    assert sorted(p.name for p in here.iterdir()) == ["f.csv", "header.csv", "log.csv", "t.csv"]
