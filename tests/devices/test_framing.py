"""The frame decoder alone: resynchronisation and counting rules, byte by byte and in bursts."""

import random
import struct

import numpy as np
import pytest

from devices.base import Counters
from devices.checks import crc16_modbus, crc16_x25, sum16
from devices.drivers import bota, robotiq
from devices.framing import FrameDecoder


def frame(i: int, bad: bool = False) -> bytes:
    body = struct.pack("<H6fIf", 0, *[float(i)] * 6, i, 25.0)
    return b"\xaa" + body + struct.pack("<H", crc16_x25(body) ^ (0x1234 if bad else 0))


def test_check_values():
    assert crc16_x25(b"123456789") == 0x906E
    assert crc16_modbus(b"123456789") == 0x4B37
    assert sum16(b"\xaa\x00\x50\x01\x00") == 0x00FB


def build(seed: int, n: int):
    """A stream of n good frames, faults between them, and what a decoder must count."""
    rng = random.Random(seed)
    parts, expect = [frame(0)], {"good": 1, "checksum_errors": 0, "resyncs": 0}
    for i in range(1, n):
        r = rng.random()
        if r < 0.05:
            parts.append(frame(i, bad=True))
            expect["checksum_errors"] += 1
        elif r < 0.10:
            parts.append(frame(i)[: rng.randint(1, 36)])
            expect["resyncs"] += 1
        elif r < 0.15:
            k = rng.choice([k for k in range(1, 60) if k % 37])
            junk = bytearray(rng.getrandbits(8) for _ in range(k))
            junk[rng.randrange(k)] = 0xAA  # a sync byte inside the garbage
            parts.append(bytes(junk))
            expect["resyncs"] += 1
        parts.append(frame(i))
        expect["good"] += 1
    return b"".join(parts), expect


@pytest.mark.parametrize("chunking", ["whole", "bytewise", "random"])
def test_resync_and_counts(chunking):
    data, expect = build(7, 600 if chunking == "bytewise" else 3000)
    c = Counters()
    d = FrameDecoder(b"\xaa", 37, bota.check_frames, c)
    if chunking == "whole":
        chunks = [data]
    elif chunking == "bytewise":
        chunks = [data[k:k + 1] for k in range(len(data))]
    else:
        rng = random.Random(3)
        chunks, k = [], 0
        while k < len(data):
            n = rng.randint(1, 300)
            chunks.append(data[k:k + n])
            k += n
    frames = np.concatenate([d.feed(ch) for ch in chunks])
    ids = np.ascontiguousarray(frames).view(bota.FRAME_DTYPE)["timestamp"].ravel()
    assert ids.tolist() == list(range(expect["good"]))  # every good frame, in order, no extra
    assert c.frames == expect["good"]
    assert c.checksum_errors == expect["checksum_errors"]
    assert c.resyncs == expect["resyncs"]


def test_burst_of_10000_frames_in_one_read():
    data = b"".join(frame(i) for i in range(10_000))
    c = Counters()
    frames = FrameDecoder(b"\xaa", 37, bota.check_frames, c).feed(data)
    assert frames.shape == (10_000, 37)
    assert c.frames == 10_000 and c.resyncs == 0 and c.checksum_errors == 0


def test_leading_partial_frame_is_not_an_error_and_two_byte_header():
    # joining a stream mid-frame: skipped quietly; then a 2-byte header protocol
    c = Counters()
    d = FrameDecoder(b"\xaa", 37, bota.check_frames, c)
    assert d.feed(frame(0)[20:] + frame(1)).shape[0] == 1
    assert (c.resyncs, c.checksum_errors) == (0, 0)

    c2 = Counters()
    d2 = FrameDecoder(b"\x20\x4e", 16, robotiq.check_frames, c2)
    good = b"\x20\x4e" + bytes(12)
    good += struct.pack("<H", crc16_modbus(good))
    # the header's first byte alone at the end of a read must be kept for the next read
    out = d2.feed(good + b"\x01\x20").shape[0] + d2.feed(b"\x4e" + good[2:] + good).shape[0]
    assert out == 3 and c2.resyncs == 1


def test_crc_rows_agree_on_the_scalar_and_the_vector_path():
    from devices.checks import crc16_modbus, crc16_modbus_rows, crc16_x25, crc16_x25_rows

    rows = np.random.default_rng(7).integers(0, 256, (12, 34)).astype(np.uint8)
    for rows_fn, scalar in ((crc16_x25_rows, crc16_x25), (crc16_modbus_rows, crc16_modbus)):
        expected = [scalar(r.tobytes()) for r in rows]
        assert rows_fn(rows).tolist() == expected  # 12 rows: vector steps
        assert [int(rows_fn(rows[i:i + 1])[0]) for i in range(12)] == expected  # one by one


def test_sample_queue_an_empty_poll_takes_no_lock_and_loses_nothing():
    """get_all of an empty queue returns at once (the loop's usual tick); what is put
    after it, even with the ready flag left set, is taken by the next call, and get()
    waits for nothing on a stale flag."""
    from devices.base import SampleQueue
    from devices.samples import ForceSample

    q = SampleQueue(4, Counters())
    with q._lock:  # held by a reader: an empty poll does not wait for it
        assert q.get_all() == []
    s = ForceSample(t_arrival_ns=1, force=np.ones(3))
    q.put_many([s])
    assert q.get_all() == [s] and q.get_all() == []
    q._ready.set()  # stale: set, with nothing queued
    assert q.get(0.0) is None
    q.put_many([s, s])
    assert q.get(0.0) is s and q.get_all() == [s]
