"""The channel modules: one schema, encoder and decoder per channel, and a recording made by
the code before them (tests/interact/data/recorded_before_channels.mcap, written by main at
a91e98f: two characters, scripted impacts at 250 Hz on character 1, mock://handle pushing
character 0 through its proxy, pause at tick 500, resume at 560, 1.2 s paced on the
simulated clock) reads and exports as it did, and replays its inputs on today's physics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from interact.channels import CHANNELS, applied, channel_of, events, feedback, samples, state
from interact.export import export_csv
from interact.recorder import read_recording
from interact.replay import plan_from_mcap
from interact.session import run_session
from interact.session_config import SessionOptions
from interact.trajectories import trajectory_from_recording
from sim.contacts import CONTACT_SLOTS, Contacts
from sim.state import BEHAVIOR_NAMES, STATE_NAMES, CharacterState
from tests.interact.channel_checks import rerecorded, validate_recording

OLD = Path(__file__).parent / "data" / "recorded_before_channels.mcap"
OLD_COUNTS = {"/devices/0/samples": 300, "/devices/1/samples": 300, "/forces/applied": 101,
              "/forces/feedback": 1141, "/characters/state": 114, "/session/events": 6,
              "/session/loop": 1}


def test_every_topic_has_one_channel():
    assert channel_of("/devices/12/samples") is samples.CHANNEL
    assert channel_of("/characters/state") is state.CHANNEL
    for bad in ("/devices/x/samples", "/devices//samples", "/forces"):
        with pytest.raises(KeyError):
            channel_of(bad)
    assert len({c.title for c in CHANNELS}) == len(CHANNELS)


def test_the_old_recording_validates_and_encodes_to_the_same_bytes():
    """What the old code wrote (JSON, one message each) is what the channel modules mean:
    every message fits the schema (no extra key, none missing), and decoding then encoding
    as JSON gives its bytes back; a batch of rows of the same messages decodes to them."""
    assert validate_recording(OLD) == OLD_COUNTS
    with OLD.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            ours = channel_of(channel.topic)
            decoded = ours.decode(message.data)
            assert ours.encode(decoded) == message.data, channel.topic
            if ours.rows is not None and channel.topic != "/forces/applied":  # no impulse
                rows = _rows_of(ours, decoded)
                data = ours.rows.pack(*rows)
                again = ours.messages(ours.encoding, data, ours.schema_data())
                if ours is state.CHANNEL:  # rows now carry the contacts too (zero here)
                    for c in again[0]["characters"]:
                        assert not any(np.any(c.pop(k)) for k in state.CONTACT_FIELDS)
                assert again == [decoded]


def _rows_of(ours, m):
    """The rows (and side list) the loop would have written for message ``m``."""
    if ours is samples.CHANNEL:
        s = samples.sample(m)
        side = [samples.extras(s)] if s.extras else []
        return [samples.row(s, m["tick"], m["t_loop"], 0, 0 if side else -1)], side
    if ours is state.CHANNEL:
        c = m["characters"]
        st = CharacterState(
            time=m["sim_time"], **{k: np.array([x[k] for x in c], float) for k in
                                   ("r", "rdot", "theta", "theta_dot", "quat")},
            rot=np.zeros((len(c), 3, 3)), omega=np.zeros((len(c), 3)),
            state=np.array([STATE_NAMES.index(x["state"]) for x in c]),
            behavior=np.array([BEHAVIOR_NAMES.index(x["behavior"]) for x in c]))
        n = len(c)
        none = Contacts(np.zeros((n, CONTACT_SLOTS, 3)), np.zeros((n, CONTACT_SLOTS, 3)),
                        np.zeros((n, 2)), np.zeros(n), np.zeros((n, 2)))
        return [state.rows(st, m["tick"], m["t"], none)], []
    return [feedback.row(m["tick"], m["t"], m["device"], m["force"], m["proxy"],
                         m["coupled"])], []


def test_the_old_recording_replays_its_inputs_identically(tmp_path):
    """Its config names settings retired since (the LQR controller's, issue 17): they are
    skipped, and the recorded inputs drive today's physics. So the device samples and the
    commands come back identical, and every channel has its messages; the motion they cause
    is today's (a recording made now replays to its state identically: test_replay.py)."""
    plan = plan_from_mcap(OLD)
    assert plan.ticks == 1200 and plan.commands_at == [(500, "pause"), (560, "resume")]
    again = tmp_path / "again.mcap"
    a, b = read_recording(OLD), rerecorded(OLD, again)
    for topic in ("/devices/0/samples", "/devices/1/samples"):
        assert a.topic(topic) == b.topic(topic), topic
    # /forces/applied now also says the impulse of each entry (force x dt), the samples
    # sitting on the ticks' grid (the impulse of a 250 Hz device held over each 1 ms step is
    # its force's); the forces are today's (the handle acts through the moving body)
    for m in b.topic("/forces/applied"):
        for e in m["routes"] + m["characters"]:
            assert e["impulse"] == [x * 0.001 for x in e["force"]]
    assert events.commands(b.topic("/session/events")) == plan.commands_at
    counts = validate_recording(again)  # (loop stats count wall time; newer channels too)
    assert {k: counts[k] for k in OLD_COUNTS if k != "/session/loop"} == {
        k: v for k, v in OLD_COUNTS.items() if k != "/session/loop"}


def test_the_old_recording_exports_and_loads_as_a_trajectory(tmp_path):
    written = {p.name: rows for p, rows in export_csv(read_recording(OLD), tmp_path)}
    assert written == {"devices_0_samples.csv": 300, "devices_1_samples.csv": 300,
                       "forces_applied.csv": 101, "forces_feedback.csv": 1141,
                       "characters_state.csv": 2 * 114, "session_events.csv": 6,
                       "session_loop.csv": 2}  # one row per character / device
    traj = trajectory_from_recording(OLD)
    assert traj.force.shape == (114, 2, 3) and np.abs(traj.force[:, 1]).max() > 500
    msgs = read_recording(OLD).topic("/characters/state")
    assert np.array_equal(traj.r, state.column(msgs, "r", float))
    ticks, force, _ = applied.character_forces(read_recording(OLD).topic("/forces/applied"), 2)
    assert len(ticks) == 101 and np.all(force[:, 0] == 0)  # the handle acts by its proxy


def test_a_recording_of_another_format_is_refused_in_one_line(tmp_path, monkeypatch, cfg):
    """This version writes interact-session/2 (binary rows) and reads /1 (JSON) too; a file
    that says another format is refused as such, not misread."""
    import interact.session
    from common.errors import UserError

    monkeypatch.setattr(interact.session, "FORMAT", "interact-session/9")
    rec = tmp_path / "future.mcap"
    run_session(SessionOptions(sim=cfg, clock="sim", speed=None, max_ticks=20, record=str(rec)))
    with pytest.raises(UserError, match=r"recorded by another version of interact \(format "
                                        r"'interact-session/9'; this one reads "
                                        r"interact-session/1, interact-session/2\)"):
        plan_from_mcap(rec)
