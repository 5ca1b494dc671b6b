"""Recordings that are damaged or crafted (issue 12, "Recordings"): a bad chunk is found by
its CRC, skipped, the rest read and the lost time range said; replay and export refuse such a
file unless --allow-damaged; metadata is checked like a config file; an output never
overwrites the input."""

from __future__ import annotations

import json
import random

import pytest
from mcap.records import Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from interact.cli import main
from interact.recorder import iter_records, read_recording, sealed


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A 2 s simulated-clock session with random impacts, recorded."""
    rec = tmp_path_factory.mktemp("damage") / "s.mcap"
    assert main(["run", "--headless", "--sim-clock", "--quiet", "--duration", "2", "--device",
                 "mock://random-impacts?seed=1&start=0.2&interval=0.5", "--record",
                 str(rec)]) == 0
    return rec


def _flipped(src, dst, byte: int, bit: int) -> None:
    data = bytearray(src.read_bytes())
    data[byte] ^= 1 << bit
    dst.write_bytes(bytes(data))


def _inside_a_chunk(path) -> int:
    """A byte in the middle of the middle chunk's data (chunk boundaries follow the wall
    clock's 50 ms flushes, so the file's middle byte may fall in a message index instead)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    c = chunks[len(chunks) // 2]
    return c.chunk_start_offset + c.chunk_length // 2


def _same(a, b) -> bool:
    return a.messages == b.messages and a.metadata == b.metadata and a.truncated == b.truncated


def test_no_single_bit_flip_changes_data_silently(recording, tmp_path):
    """Issue 12: of 25 single-bit flips, 13 exported changed data with no note and 5 crashed
    (LZ4F_decompress failed). Now each flip is either reported as damage (or, in the
    metadata record, as a one-line refusal) or left the data exactly as it was (a flip in
    the file's index, which is not read)."""
    orig = read_recording(recording)
    size = recording.stat().st_size
    rng = random.Random(12)
    seen = {"damage": 0, "refused": 0, "unchanged": 0}
    for _ in range(25):
        bad = tmp_path / "flip.mcap"
        _flipped(recording, bad, rng.randrange(size), rng.randrange(8))
        try:
            got = read_recording(bad)
        except Exception as exc:  # noqa: BLE001 - only a one-line UserError is allowed
            from common.errors import UserError

            assert isinstance(exc, UserError), repr(exc)
            seen["refused"] += 1
            continue
        if got.damage:
            seen["damage"] += 1
        else:
            assert _same(got, orig), "a flip changed the data and nothing said so"
            seen["unchanged"] += 1
    assert seen["damage"] >= 15, seen  # most of the file is chunks of messages


def test_a_bad_chunk_is_skipped_the_rest_read_and_its_time_range_said(recording, tmp_path,
                                                                       capsys):
    orig = read_recording(recording)
    bad = tmp_path / "bad.mcap"
    _flipped(recording, bad, _inside_a_chunk(recording), 3)
    got = read_recording(bad)
    assert len(got.damage) == 1
    assert "fails its CRC" in got.damage[0] or "does not decompress" in got.damage[0]
    ((t0, t1),) = got.lost
    assert 0 < t0 < t1 < 2.0
    # what is gone is one chunk's messages, of whichever channels it held (chunks close on
    # the recorder's wall clock, so which those are varies), all within the range said (the
    # chunk's own first and last log time, from the file's summary: consecutive chunks
    # overlap in log time, so the good messages around it would not bound it); every other
    # message is there, in order
    log0 = next(m[0] - round(m[2]["t"] * 1e9) for m in orig.messages["/characters/state"])
    missing = 0
    for topic, msgs in orig.messages.items():
        kept = got.messages.get(topic, [])
        assert [m for m in msgs if m in kept] == kept, topic
        gone = [(m[0] - log0) * 1e-9 for m in msgs if m not in kept]  # session time, s
        assert all(t0 - 1e-6 <= t <= t1 + 1e-6 for t in gone), (topic, min(gone), max(gone))
        missing += len(gone)
    assert missing > 0
    # replay and export refuse it, naming the damage and the time lost ...
    for argv in (["replay", str(bad), "--as-fast-as-possible", "--headless", "--quiet"],
                 ["export", str(bad), "--csv", str(tmp_path / "csv")]):
        capsys.readouterr()
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"lost: t = {t0:.3f} s to {t1:.3f} s" in err[0], err
        assert "--allow-damaged" in err[0]
    # ... and use the rest when told, saying so
    assert main(["export", str(bad), "--csv", str(tmp_path / "csv"), "--allow-damaged"]) == 0
    assert "interact: warning: " in capsys.readouterr().err


def _rewrite(src, dst, session: dict | None = None, end: dict | None = None) -> None:
    """``src`` with some interact.session / interact.end values replaced (and the metadata
    CRC made to match, as a crafted file would)."""
    with open(dst, "wb") as f:
        w = Writer(f, compression=CompressionType.LZ4)
        w.start(profile="interact", library="test")
        schemas: dict[int, int] = {}
        chans: dict[int, int] = {}
        for rec, cut in iter_records(src):
            if cut:
                break
            if isinstance(rec, Schema):
                schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                chans[rec.id] = w.register_channel(rec.topic, rec.message_encoding,
                                                   schemas[rec.schema_id], rec.metadata)
            elif isinstance(rec, Message):
                w.add_message(chans[rec.channel_id], rec.log_time, rec.data, rec.publish_time)
            elif isinstance(rec, Metadata):
                values = {k: v for k, v in rec.metadata.items() if k != "crc32"}
                values.update({"interact.session": session, "interact.end": end}.get(rec.name)
                              or {})
                w.add_metadata(rec.name, sealed(values))
        w.finish()


def _devices_with_route_key(recording) -> str:
    devs = json.loads(read_recording(recording).session["devices"])
    devs[0]["route"]["bogus"] = 1
    return json.dumps(devs)


@pytest.mark.parametrize("session, end, expected", [
    ({"dt": "0.0"}, None, "[interact.session] dt = 0.0: must be >= 1e-05"),  # ZeroDivision
    ({"characters": "100000"}, None, "[interact.session] characters = 100000: must be <= "
                                     "10000"),  # hung
    ({"characters": "7"}, None, "[interact.session] characters = 7: the recording's "
                                "/characters/state has 1"),
    (None, {"ticks": str(10**12)}, "[interact.end] ticks = 1000000000000: must be <= "),
    ({"devices": "ROUTE"}, None, "route: unknown route key 'bogus'"),  # TypeError
    ({"dt": "fast"}, None, "[interact.session] dt = 'fast': not a value"),
])
def test_crafted_metadata_is_refused_like_a_bad_config(recording, tmp_path, capsys, session,
                                                       end, expected):
    """Issue 12: dt = 0 was a ZeroDivisionError, characters = 100000 a hang, ticks = 10^12 a
    replay that ran for ever, an unknown route key a TypeError."""
    if session and session.get("devices") == "ROUTE":
        session = {"devices": _devices_with_route_key(recording)}
    crafted = tmp_path / "crafted.mcap"
    _rewrite(recording, crafted, session, end)
    assert not read_recording(crafted).damage  # well-formed: only its values are wrong
    capsys.readouterr()
    assert main(["replay", str(crafted), "--as-fast-as-possible", "--headless", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"interact: error: {crafted}: "), err
    assert expected in err[0], err[0]


@pytest.mark.parametrize("option", ["--record", "--out"])
def test_replay_never_overwrites_its_input(recording, capsys, option):
    """Issue 12: ``replay X.mcap --record X.mcap`` silently replaced the recording."""
    before = recording.read_bytes()
    capsys.readouterr()
    assert main(["replay", str(recording), "--as-fast-as-possible", "--headless", option,
                 str(recording.parent / "." / recording.name)]) == 2
    assert "is the same file as FILE" in capsys.readouterr().err
    assert recording.read_bytes() == before


def test_a_recording_with_a_position_that_is_not_finite_is_refused_by_its_tick(tmp_path,
                                                                                capsys):
    """As a trajectory CSV's row: render and plot of a recording whose /characters/state
    holds NaN (or 1e30) refuse it naming the tick, instead of drawing nothing or garbage."""
    from dataclasses import replace

    import numpy as np

    from interact.channels import state as state_channel
    from interact.recorder import Recorder
    from sim.config import load_sim_config
    from sim.world import World

    world = World(load_sim_config(), 1)
    path = tmp_path / "nan.mcap"
    rec = Recorder.open(path, {"format": "interact-session/2"}, [], 0)
    for tick in range(3):
        s = world.state()
        if tick == 2:
            s = replace(s, r=np.array([[np.nan, 0.8, 0.0]]))
        rec.add_row(state_channel.CHANNEL.topic, tick * 10_000_000,
                    state_channel.rows(s, tick, tick * 0.01, world.contacts()))
    rec.close()
    for argv in (["render", str(path), "--out", str(tmp_path / "x.mp4")],
                 ["plot", str(path), "--out", str(tmp_path / "x.png")]):
        capsys.readouterr()
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "/characters/state at tick 2: r is not finite" in err, err
