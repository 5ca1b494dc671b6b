"""Handles in sessions: the proxy pushes the character, the handle feels it, the recording
replays, and an unplugged handle gets zero force before the session hears of it."""

from __future__ import annotations

import time

import numpy as np
import pytest

from devices.emulators.diy_handle import DIYHandleEmulator
from interact.recorder import read_recording
from interact.replay import plan_from_mcap
from interact.session import Session, run_session
from interact.session_config import DeviceEntry, SessionOptions, session_coupling
from sim.coupling import CouplingConfig

# The grip goes 5 cm in and out along z (toward the character) once every 2 s: with the
# default coupling (x10, origin 0.45 m before the chest) the proxy presses the chest at ~1.5 s.
PUSH_URL = "mock://handle?trajectory=line&axis=z&radius=0.05&freq=0.5"


def _handle_session(cfg, rec, seconds=2.5, snapshot=None, **kw) -> Session:
    opts = SessionOptions(sim=cfg, devices=[DeviceEntry(PUSH_URL)], clock="sim", speed=None,
                          duration=seconds, record=str(rec), **kw)
    return Session(opts, snapshot=snapshot)


def test_a_handle_pushes_the_character_through_its_proxy_and_feels_it(tmp_path, cfg):
    from interact.frontend import render_snapshot, status_lines
    from interact.loop_snapshot import COUPLED, SnapshotBuffer

    rec = tmp_path / "handle.mcap"
    buf = SnapshotBuffer(1, 1)
    try:
        session = _handle_session(cfg, rec, snapshot=buf)
        assert session.world.layout.proxy_body.size == 1  # built with the handle's proxy
        result = session.run()
        snap = buf.read()
    finally:
        buf.close()
    assert result.stop_reason == "end"
    got = read_recording(rec)
    states = got.topic("/characters/state")
    z = np.array([m["characters"][0]["r"][2] for m in states])
    vz = np.array([m["characters"][0]["rdot"][2] for m in states])
    assert z[0] == pytest.approx(0.0, abs=1e-6) and z[-1] < -0.1  # pushed back (-z)
    fb = got.topic("/forces/feedback")
    assert [m["tick"] for m in fb] == list(range(2500))  # one command per tick, coupled
    assert all(m["device"] == 0 and m["coupled"] for m in fb)
    force = np.array([m["force"] for m in fb])
    proxy = np.array([m["proxy"] for m in fb])
    assert np.linalg.norm(force, axis=1).max() <= 10.0 + 1e-9  # mock://handle's max_force
    # the contact: one block of ticks in which the hand is pushed back toward the user
    # (+z) while the character it pushes is sent back (-z)
    touching = np.flatnonzero(force[20:, 2] > 0.5) + 20
    assert touching.size > 100 and np.all(np.diff(touching) == 1)
    assert force[touching, 2].max() > 5.0
    assert np.abs(force[touching, :2]).max() < 0.2 * force[touching, 2].max()
    start, end = np.interp(touching[[0, -1]], [m["tick"] for m in states], vz)
    assert end - start < -0.3  # m/s: the push sped the character backwards
    # the proxy stood at the body while the grip went on: the spring stretched
    k = int(np.argmax(force[:, 2]))
    target = 0.45 + 10 * 0.05 * np.sin(np.pi * k * cfg.world.dt)
    assert proxy[k, 2] - target > 0.05
    # what the window draws: the proxy where the world has it, the force on the HUD
    assert snap.proxy_state[0] == COUPLED
    assert np.allclose(snap.proxy[0], proxy[-1]) and snap.proxy_radius[0] == 0.06
    assert np.allclose(snap.feedback[0], force[-1])
    drawn = render_snapshot(snap)
    assert np.allclose(drawn.proxy, proxy[-1:]) and np.allclose(drawn.proxy_radius, 0.06)
    assert "coupled" in status_lines(snap)[1]


def test_a_handle_session_replays_its_trajectory_and_forces(tmp_path, cfg, cli):
    rec = tmp_path / "handle.mcap"
    _handle_session(cfg, rec, seconds=2.0).run()
    plan = plan_from_mcap(rec)
    again = tmp_path / "again.mcap"
    opts = SessionOptions(sim=plan.cfg, n_characters=plan.n_characters, devices=plan.devices,
                          clock="sim", speed=None, max_ticks=plan.ticks, record=str(again),
                          commands_at=plan.commands_at)
    run_session(opts)
    a, b = read_recording(rec), read_recording(again)
    assert a.topic("/characters/state") == b.topic("/characters/state")
    assert a.topic("/forces/feedback") == b.topic("/forces/feedback")  # recomputed, equal
    # `interact replay` checks both by itself
    r = cli("replay", rec, "--as-fast-as-possible", "--headless")
    assert r.returncode == 0, r.stderr
    assert "max |dr| 0 m" in r.stdout
    assert "recomputed handle forces vs recorded: 2000 commands compared, max |dF| 0 N" \
        in r.stdout


def test_the_recorded_coupling_is_the_one_replayed(tmp_path, cfg):
    """A replay couples with what the recording says (config and device limits), not with
    today's configs/coupling.toml."""
    rec = tmp_path / "stiff.mcap"
    soft = CouplingConfig(stiffness=1500.0, offset=(0.0, 1.1, 0.4))
    _handle_session(cfg, rec, seconds=0.2, coupling=soft).run()
    entry = plan_from_mcap(rec).devices[0]
    assert entry.coupling == soft
    assert entry.feed.info["spec"]["max_force"] == 10.0


def test_the_session_config_overrides_the_coupling_file(tmp_path):
    from interact.session_config import load_session_config

    path = tmp_path / "session.toml"
    path.write_text("[coupling]\nstiffness = 1234.0\n[[device]]\nurl = 'mock://handle'\n"
                    "[device.coupling]\noffset = [0.5, 1.0, 0.5]\n")
    cfg, _, tables = load_session_config(str(path))
    base = session_coupling(cfg)
    assert base.stiffness == 1234.0 and base.damping == CouplingConfig().damping
    from interact.session_config import device_entries

    (entry,) = device_entries([], tables, 1, base)
    assert entry.coupling.offset == (0.5, 1.0, 0.5) and entry.coupling.stiffness == 1234.0


def test_unplugging_a_handle_zeroes_its_force_first_and_the_session_goes_on(tmp_path, cfg):
    rec = tmp_path / "unplug.mcap"
    # the proxy starts pressed into the character's left side: a steady force on the grip
    press = CouplingConfig(offset=(0.22, 1.1, 0.0))
    with DIYHandleEmulator(rate_hz=1000) as emu:
        url = f"diy-handle://{emu.port}?rate=1000&silence=0.15"
        # each step waits for what the session saw, counted in its own ticks; the duration
        # is only a cap (a loaded machine takes longer, it does not fail)
        opts = SessionOptions(sim=cfg, devices=[DeviceEntry(url)], clock="wall", duration=60.0,
                              record=str(rec), coupling=press)
        marks: dict[str, int] = {}
        ticks_at: dict[str, int] = {}

        def on_tick(s: Session) -> None:
            now = time.perf_counter_ns()
            if "frozen" not in marks and s.tick > 50 and np.abs(s.feedback[0]).max() > 0.2:
                emu.frozen = True  # the board hangs, pushed: its USB cable is pulled
                marks["frozen"] = now
            elif "frozen" in marks and "down" not in marks and s.slots[0].down_since is not None:
                marks["down"] = now  # the session heard of it
                ticks_at["down"] = s.tick
            elif "down" in marks and "thawed" not in marks and s.tick > ticks_at["down"] + 100:
                emu.frozen = False  # plugged back in, 100 ticks later
                marks["thawed"] = now
            elif "thawed" in marks and s.slots[0].down_since is None and s.coupled_ticks[0]:
                ticks_at.setdefault("back", s.tick)
                if s.tick > ticks_at["back"] + 300:  # it went on, coupled again
                    s.stop("enough")

        session = Session(opts, on_tick=on_tick)
        dev = session.slots[0].dev
        sent: list[tuple[int, float]] = []
        real_send = dev._send_force

        def spy(f: np.ndarray) -> None:  # what went to the board, when
            sent.append((time.perf_counter_ns(), float(f[0])))
            real_send(f)

        dev._send_force = spy
        result = session.run()
        board = list(emu.forces)
    assert {"frozen", "down", "thawed"} <= set(marks)
    assert result.stop_reason == "enough"  # it went on after the handle came back
    got = read_recording(rec)
    events = got.topic("/session/events")
    # the disconnect the pulled cable caused (a loaded machine may starve the board's thread
    # into an earlier, shorter one), and the reconnect after it
    lost = next(e for e in events if e["kind"] == "disconnected"
                and session.t0_ns + e["t_event"] * 1e9 > marks["frozen"])
    back = next(e for e in events if e["kind"] == "reconnected" and e["tick"] >= lost["tick"])
    t_lost = session.t0_ns + round(lost["t_event"] * 1e9)
    t_back = session.t0_ns + round(back["t_event"] * 1e9)
    before = [f for t, f in sent if t < marks["frozen"]]
    assert abs(before[-1]) > 0.1  # it was pushing when the cable went
    zero_at = next(t for t, f in sent if marks["frozen"] < t and f == 0.0 and t < t_lost)
    # after the zero, nothing until the handle is back
    assert all(f == 0.0 for t, f in sent if zero_at <= t < t_back)
    assert any(t > t_back and f != 0.0 for t, f in sent)
    assert any(f == (0.0,) and marks["frozen"] < t < marks["thawed"] for t, f in board)
    # the recording: the proxy let go at the disconnect, was coupled again after it
    fb = got.topic("/forces/feedback")
    released = [m for m in fb if lost["tick"] <= m["tick"] < back["tick"]]
    assert released and not any(m["coupled"] for m in released)
    assert all(m["force"] == [0.0, 0.0, 0.0] for m in released)
    assert any(m["coupled"] for m in fb if m["tick"] > back["tick"])
    ticks = [m["tick"] for m in got.topic("/characters/state")]
    assert max(ticks) > back["tick"] + 200
