"""Replay: recordings reproduce their sessions exactly; CSV force logs replay as the sim's push."""

from __future__ import annotations

import numpy as np
import pytest

from common.errors import UserError
from devices import SimClock
from interact.forcelog import CsvOptions
from interact.recorder import read_recording
from interact.replay import plan_from_csv
from sim.impacts import surface_point
from sim.trajectory import read_trajectory


def _states(path):
    """The recorded state channel, keyed by tick (``t`` is wall time in a live session)."""
    return {m["tick"]: m["characters"] for m in read_recording(path).topic("/characters/state")}


def test_random_impacts_session_replays_identically(tmp_path, cli):
    """A mock random-impacts session, recorded, replayed twice: identical trajectories,
    and the replay's state channel is the recorded one."""
    rec = tmp_path / "session.mcap"
    r = cli("run", "--headless", "--sim-clock", "--duration", "5", "--characters", "2",
            "--device", "mock://random-impacts?seed=11&start=0.5&interval=1.5#character=0",
            "--device", "mock://random-impacts?seed=12&start=1.0&interval=2.0#character=1",
            "--record", rec, "--quiet")
    assert r.returncode == 0, r.stderr
    outs = []
    for k in range(2):
        out, again = tmp_path / f"replay{k}.csv", tmp_path / f"replay{k}.mcap"
        r = cli("replay", rec, "--as-fast-as-possible", "--out", out, "--record", again)
        assert r.returncode == 0, r.stderr
        assert "max |dr| 0 m" in r.stdout  # the command's own check against the recording
        outs.append((out, again))
    assert outs[0][0].read_bytes() == outs[1][0].read_bytes()
    recorded, replayed = _states(rec), _states(outs[0][1])
    assert len(recorded) == 500 and recorded == replayed
    traj = read_trajectory(outs[0][0])
    assert len(traj["t"]) == 2 * 501
    # the impacts happened: forces in the trajectory, both characters moved
    assert np.abs(traj["fz"]).max() > 50
    for i in (0, 1):
        sel = traj["id"] == i
        moved = np.hypot(traj["x"][sel][-1] - traj["x"][sel][0],
                         traj["z"][sel][-1] - traj["z"][sel][0])
        assert moved > 0.05


def test_live_recording_replays_to_its_recorded_state(tmp_path, cli):
    """A wall-clock session (threads, real pacing) replays on the simulated clock to the
    state it recorded: the same samples at the same ticks give the same world, exactly."""
    rec = tmp_path / "live.mcap"
    r = cli("run", "--headless", "--duration", "2.5", "--record", rec, "--quiet",
            "--device", "mock://random-impacts?seed=3&start=0.3&interval=0.7")
    assert r.returncode == 0, r.stderr
    again = tmp_path / "again.mcap"
    r = cli("replay", rec, "--as-fast-as-possible", "--record", again)
    assert r.returncode == 0, r.stderr
    recorded, replayed = _states(rec), _states(again)
    assert len(recorded) > 200 and recorded == replayed
    applied = read_recording(again).topic("/forces/applied")
    assert any(m["characters"] for m in applied)


PUSH = 200.0  # N for 0.1 s on the chest: the sim core's "steps back and stays up" push


def test_csv_single_push_is_the_sims_push(tmp_path, cli, cfg):
    """A CSV force log with one push (world frame, point on the chest)
    replays into the push `interact simulate --impact` describes: the character steps back
    with it and stays upright."""
    p = surface_point(cfg.character, 1.0, 0.0) + [0.0, cfg.character.com_height, 0.0]
    log = tmp_path / "push.csv"
    log.write_text("# a push from another lab\nt,fx,fy,fz,px,py,pz\n0,0,0,0,0,0,0\n"
                   f"1.0,0,0,{-PUSH},{p[0]},{p[1]},{p[2]}\n1.1,0,0,0,0,0,0\n")
    out, ref = tmp_path / "replay.csv", tmp_path / "sim.csv"
    r = cli("replay", log, "--as-fast-as-possible", "--out", out, "--duration", "5", "--quiet")
    assert r.returncode == 0, r.stderr
    r = cli("simulate", "--impact", f"at=1,force={PUSH},h=1.0,pos=0,dir=0", "--duration", "5",
            "--out", ref)
    assert r.returncode == 0, r.stderr
    a, b = read_trajectory(out), read_trajectory(ref)
    assert len(a["t"]) == len(b["t"]) == 501
    for c in ("x", "y", "z", "theta_x", "theta_z"):
        np.testing.assert_allclose(a[c], b[c], atol=2e-3, err_msg=c)
    # a row reports the force of the step that ended at its time: the same rows as the sim's
    np.testing.assert_array_equal(a["fz"], b["fz"])
    assert np.count_nonzero(a["fz"] == -PUSH) == 10 and np.count_nonzero(a["fz"]) == 10
    assert -0.4 < a["z"][-1] < -0.2 and abs(a["x"][-1]) < 0.01  # stepped back ~0.3 m
    assert set(a["state"]) == {"upright"}


def test_csv_units_columns_and_frames(tmp_path, cfg):
    """Their names and units (ms, kN, mm) read as ours; points in S_r when told."""
    ours = tmp_path / "ours.csv"
    ours.write_text("t,fx,fy,fz,px,py,pz\n0.5,1,2,-30,0,0.2,0.1\n0.75,0,0,0,0,0,0\n")
    theirs = tmp_path / "theirs.csv"
    theirs.write_text("time;Fx;Fy;Fz;X;Y;Z\n500;0.001;0.002;-0.03;0;200;100\n"
                      "750;0;0;0;0;0;0\n")
    a = plan_from_csv(ours, cfg, 1, CsvOptions(point_frame="body"))
    b = plan_from_csv(theirs, cfg, 1, CsvOptions(
        columns={"t": "time", "fx": "Fx", "fy": "Fy", "fz": "Fz", "px": "X", "py": "Y",
                 "pz": "Z"}, units={"time": "ms", "force": "kN", "length": "mm"},
        point_frame="body"))
    got = []
    for plan in (a, b):  # each log's replay device, on a simulated clock past its end
        clock = SimClock(1_000_000_000)
        with plan.devices[0].feed(clock) as dev:
            got.append(dev.poll())
    sa, sb = got
    assert [s.t_arrival_ns for s in sa] == [s.t_arrival_ns for s in sb] == [500_000_000,
                                                                            750_000_000]
    for x, y in zip(sa, sb, strict=True):
        np.testing.assert_allclose(x.force, y.force)
        np.testing.assert_allclose(x.extras["point_body"], y.extras["point_body"])
    assert a.devices[0].route.hold_s == 0.0  # a log's rows hold until the next row
    assert a.default_duration == pytest.approx(5.75)


@pytest.mark.parametrize("text,msg", [
    ("t,fx,fy,fz\n0,0,0,0\n1.0,0,0,abc\n", r"line 3: column fz: 'abc' is not a number"),
    ("t,fx,fy,fz\n0,0,0,0\n1.0,0,0\n", r"line 3: 3 fields, the header has 4"),
    ("t,fx,fy\n0,0,0\n", r"line 1: header lacks column\(s\) fz"),
    ("t,fx,fy,fz\n1,0,0,0\n0.5,0,0,0\n", r"line 3: t = 0.5 goes back in time"),
    ("t,fx,fy,fz\n0,0,0,nan\n", r"line 2: column fz: 'nan' is not finite"),
    ("t,fx,fy,fz,px\n0,0,0,0,1\n", r"give all of px, py, pz or none"),
])
def test_csv_bad_rows_are_refused_with_their_line(tmp_path, cfg, text, msg):
    log = tmp_path / "bad.csv"
    log.write_text(text)
    with pytest.raises(UserError, match=msg):
        plan_from_csv(log, cfg, 1, CsvOptions())


def test_replay_refuses_a_bad_log_as_one_line(tmp_path, cli):
    log = tmp_path / "bad.csv"
    log.write_text("t,fx,fy,fz\n0,0,0,0\n0.5,1,2,3\n0.6,x,0,0\n")
    out = tmp_path / "out.csv"
    r = cli("replay", log, "--as-fast-as-possible", "--out", out)
    assert r.returncode == 2
    assert r.stderr.strip() == (f"interact: error: {log}: line 4: column fx: 'x' is not a "
                                "number")
    assert not out.exists()


def _write_log(path, rows: int, period_s: float, tail: str = "") -> None:
    t = np.arange(rows) * period_s
    a = np.column_stack([t, np.zeros(rows), np.zeros(rows), np.full(rows, -20.0)])
    np.savetxt(path, a, fmt=["%.6f", "%g", "%g", "%g"], delimiter=",", header="t,fx,fy,fz",
               comments="")
    if tail:
        with open(path, "a") as f:
            f.write(tail)


def _peak_own_memory_mb(argv: list[str], cwd) -> tuple[int, float]:
    """``interact ARGV`` in a child; its exit code and the peak of its own memory (MB): its
    peak resident size (VmHWM: ``ru_maxrss`` keeps the forked parent's size across exec)
    less the libraries' file pages resident at the end (RssFile). Those are clean pages of
    files such as LLVM's 178 MB library, shared and dropped by the kernel at will, and how
    many a process maps depends on what the page cache holds (68-98 MB of LLVM's for the
    same replay: the peak resident size of one replay varied from 193 to 231 MB)."""
    import subprocess
    import sys

    code = ("from interact.cli import main\n"
            f"rc = main({argv!r})\n"
            "kb = {x.split(':')[0]: int(x.split()[1]) for x in open('/proc/self/status')\n"
            "      if x.startswith(('VmHWM:', 'RssFile:'))}\n"
            "print(rc, (kb['VmHWM'] - kb['RssFile']) / 1024)\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True,
                       timeout=900)  # a bound on a hang: a loaded machine is slower
    assert r.returncode == 0 and len(r.stdout.split()) >= 2, (r.stdout, r.stderr)
    rc, mb = r.stdout.split()[-2:]
    return int(rc), float(mb)


def test_a_long_csv_log_replays_in_bounded_memory(tmp_path):
    """Issue 12: a 1 M-row log took 1.45 GB (10 M rows 13.9 GB): every row became a dict
    before anything ran. Now the log is streamed: 150,000 rows (1.5 s at 100 kHz, every one
    delivered to the session) take within a few MB of what a 1,000-row log takes (the old
    reader took ~220 MB more for these rows), ~87 MB of the process's own, cold numba cache
    or warm, since what the cache lacks compiles in a child (compiled in-process: 145 MB)."""
    peaks = []
    for rows in (1_000, 150_000):
        _write_log(tmp_path / "log.csv", rows, 1e-5)
        rc, peak = _peak_own_memory_mb(["replay", "log.csv", "--as-fast-as-possible",
                                        "--headless", "--quiet", "--tail", "0"], tmp_path)
        assert rc == 0
        peaks.append(peak)
    assert peaks[1] - peaks[0] < 30, peaks
    assert peaks[1] < 120, peaks


def test_a_replay_reads_only_the_rows_it_replays(tmp_path, capsys):
    """With --duration the rows after the end are neither checked nor read (the time a
    replay takes follows what it replays, not the file's size): a bad row after 1 s stops a
    whole replay but not a one-second one."""
    from interact.cli import main

    _write_log(tmp_path / "log.csv", 150_001, 1e-5, tail="3.0,0,0,oops\n")
    assert main(["replay", str(tmp_path / "log.csv"), "--as-fast-as-possible", "--headless",
                 "--quiet", "--duration", "1"]) == 0
    assert main(["replay", str(tmp_path / "log.csv"), "--as-fast-as-possible", "--headless",
                 "--quiet"]) == 2
    assert "line 150003: column fz: 'oops' is not a number" in capsys.readouterr().err


def test_a_force_the_world_cannot_take_stops_the_replay_with_the_recording_closed(tmp_path,
                                                                                   capsys):
    """Issue 12: a CSV force log with -1e12 N made MuJoCo reset the world and the replay
    said nothing. Now the session stops at that tick with one line naming the time and the
    character (exit 2), the recording is closed with the error in it, and no --out is
    written from a run that failed."""
    from interact.cli import main
    from tests.interact.channel_checks import validate_recording

    log, rec, out = tmp_path / "huge.csv", tmp_path / "huge.mcap", tmp_path / "out.csv"
    log.write_text("t,fx,fy,fz\n0,0,0,0\n0.5,0,0,-1e12\n0.6,0,0,0\n")
    capsys.readouterr()
    assert main(["replay", str(log), "--as-fast-as-possible", "--headless", "--quiet",
                 "--record", str(rec), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "t = 0.500 s: character 0 (external force 1e+12 N): MuJoCo: Nan, Inf or huge " \
           "value in QACC" in err and "stopped instead of resetting the world" in err
    r = read_recording(rec)
    assert r.metadata["interact.end"]["stop_reason"] == "error"
    assert float(r.metadata["interact.end"]["sim_time"]) == pytest.approx(0.5)
    assert [e["kind"] for e in r.topic("/session/events")][-2:] == ["error", "stopped"]
    assert validate_recording(rec)["/session/events"] >= 3
    assert not out.exists() and list(tmp_path.glob(".out*")) == []
