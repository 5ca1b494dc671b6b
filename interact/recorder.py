"""Session recordings in MCAP: what the devices sent, what acted on the characters, and how
they moved, on the channels of :mod:`interact.channels` (each with its schema, so Foxglove
and PlotJuggler read them as they are). This module is the file: writing it from the loop,
and reading it back.

Times: each message's log time is the Unix time of the tick it belongs to (of a batch of
rows: its first row's); a sample's publish time is the Unix time it arrived. Inside the
messages, ``t`` is seconds since the session started (``tick`` is the loop tick, the key
that replay uses).

The tick-rate channels are written as rows (interact.channels.base): the loop appends one
tuple per row, and every ``batch_ms`` (10 ms) each channel's rows go out as one message.

Metadata ``interact.session`` holds the format version, the config TOML as read, versions,
the devices and their routes; ``interact.end`` (written on a clean close) the totals.

Chunks (LZ4: its worst-case flush on the loop thread is ~0.1 ms, zstd's several times that)
are closed and flushed every ``flush_ms`` (50 ms by default), so a session killed
with SIGKILL loses at most that much; :func:`read_recording` reads such a file up to its last
complete chunk. A write error (full disk) stops recording and is reported by ``error``.
"""

from __future__ import annotations

import json
import sys
import time
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from common.errors import UserError
from common.paths import open_for_writing
from interact.channels import CHANNELS, SCHEMA_ENCODING, messages_of
from interact.mcapscan import ScanReport, scan

FORMAT = "interact-session/2"  # 2: binary rows on the tick-rate channels
FORMATS = ("interact-session/1", FORMAT)  # what this version reads and replays
BATCH_MS = 10.0
PROFILE = "interact"


@dataclass
class Recorder:
    """Writes one session to ``path``; every method is cheap enough for the loop."""

    path: Path
    device_names: list[str]
    t0_unix_ns: int
    flush_ms: float = 50.0
    error: str | None = None
    _writer: Writer | None = field(default=None, repr=False)
    _f: Any = field(default=None, repr=False)
    _ch: dict[str, tuple[int, Any]] = field(default_factory=dict, repr=False)  # id, channel
    _rows: dict[str, list[Any]] = field(default_factory=dict, repr=False)  # pending, per topic
    _side: dict[str, list[Any]] = field(default_factory=dict, repr=False)
    _first_ns: dict[str, tuple[int, int]] = field(default_factory=dict, repr=False)
    _last_flush: float = 0.0
    _last_batch: float = 0.0
    messages: int = 0  # messages (rows) recorded

    @classmethod
    def open(cls, path: str | Path, metadata: dict[str, str], device_names: list[str],
             t0_unix_ns: int, flush_ms: float = 50.0) -> Recorder:
        """Create the file; an unwritable path is a one-line UserError here, at the start."""
        p = Path(path)
        f = open_for_writing(p, "--record", "wb")
        rec = cls(p, list(device_names), t0_unix_ns, flush_ms)
        rec._f = f
        rec._writer = Writer(f, chunk_size=1 << 20, compression=CompressionType.LZ4,
                             enable_data_crcs=True)  # the metadata is covered too
        rec._guard(rec._start, metadata)
        if rec.error:
            rec.close()
            raise UserError(f"--record {p}: {rec.error.split(': ', 1)[-1]}")
        return rec

    def _start(self, metadata: dict[str, str]) -> None:
        w = self._writer
        assert w is not None
        w.start(profile=PROFILE, library="interact")
        w.add_metadata("interact.session", sealed(metadata))

        for c in CHANNELS:
            sid = w.register_schema(c.title, SCHEMA_ENCODING, c.schema_data())
            for i, name in (enumerate(self.device_names) if c.per_device else [(None, None)]):
                topic = c.topic_of(i)
                meta = {"device": name} if name is not None else {}
                self._ch[topic] = (w.register_channel(topic, c.encoding, sid, meta), c)
        w.flush()
        self._last_flush = self._last_batch = time.perf_counter()

    def _guard(self, fn, *args) -> None:
        if self.error is not None:
            return
        try:
            fn(*args)
        except OSError as exc:
            self.error = f"recording to {self.path} failed: {exc.strerror or exc}"

    # -- the loop's calls ---------------------------------------------------------------
    def write(self, topic: str, t_ns: int, obj: dict[str, Any],
              publish_ns: int | None = None) -> None:
        """One message; ``t_ns`` (and ``publish_ns``) in ns since the session started."""
        if self.error is not None or self._writer is None:
            return
        cid, channel = self._ch[topic]
        log = self.t0_unix_ns + t_ns
        pub = log if publish_ns is None else self.t0_unix_ns + publish_ns
        self.messages += 1
        self._guard(self._writer.add_message, cid, log, channel.encode(obj), pub)

    def add_row(self, topic: str, t_ns: int, row: Any, publish_ns: int | None = None) -> None:
        """One row (a tuple, or a structured array of rows) of a rows channel; it goes out
        with the channel's next batch."""
        pending = self._rows.get(topic)
        if pending is None:  # a new batch starts at ``t_ns``
            pending = self._rows[topic] = []
            self._first_ns[topic] = (t_ns, t_ns if publish_ns is None else publish_ns)
        pending.append(row)
        self.messages += 1 if type(row) is tuple else len(row)

    def side_index(self, topic: str, value: Any) -> int:
        """Where ``value`` (a row's variable part) sits in the topic's next batch: the same
        as the row before it, or appended."""
        side = self._side.setdefault(topic, [])
        if not side or side[-1] != value:
            side.append(value)
        return len(side) - 1

    def _write_batch(self, topic: str) -> None:
        """The topic's pending rows as one message."""
        pending = self._rows.pop(topic)
        cid, channel = self._ch[topic]
        t_ns, pub_ns = self._first_ns.pop(topic)
        data = channel.rows.pack(pending, self._side.pop(topic, ()))
        self._guard(self._writer.add_message, cid, self.t0_unix_ns + t_ns, data,
                    self.t0_unix_ns + pub_ns)

    def _write_batches(self) -> None:
        for topic in list(self._rows):
            self._write_batch(topic)

    def maybe_flush(self) -> None:
        """Every ``batch_ms`` each topic's rows go out, all in one call (packing is cheap:
        a few µs a topic, so one tick in ten pays for them rather than one in three); every
        ``flush_ms`` (in a call that packed nothing) the chunk is closed and the file flushed
        (so SIGKILL loses at most ``flush_ms`` + ``batch_ms``)."""
        if self._writer is None:
            return
        now = time.perf_counter()
        if self._rows and now - self._last_batch >= BATCH_MS * 1e-3:
            self._last_batch = now
            self._write_batches()
        elif now - self._last_flush >= self.flush_ms * 1e-3:
            self._last_flush = now  # what is still pending goes in the next chunk
            self._guard(self._writer.flush)

    def close(self, end: dict[str, str] | None = None) -> None:
        """Write the summary (and ``end`` metadata) and close; safe after an error."""
        if self._writer is not None and self.error is None:
            self._write_batches()
        w, self._writer = self._writer, None
        if w is not None and self.error is None:
            if end:
                self._guard(w.add_metadata, "interact.end", sealed(end))
            self._guard(w.finish)
        if self._f is not None:
            try:
                self._f.close()
            except OSError as exc:
                if self.error is None:
                    self.error = f"recording to {self.path} failed: {exc.strerror or exc}"
            self._f = None


def _metadata_crc(values: dict[str, str]) -> str:
    body = json.dumps({k: v for k, v in values.items() if k != "crc32"}, sort_keys=True)
    return f"{zlib.crc32(body.encode()):08x}"


def sealed(values: dict[str, str]) -> dict[str, str]:
    """Metadata with its own CRC (``crc32``): MCAP checks chunks, not metadata records, and a
    file cut short has no data-section CRC either."""
    return {**values, "crc32": _metadata_crc(values)}


def _unsealed(name: str, values: dict[str, str], damage: list[str]) -> dict[str, str]:
    """The metadata without its CRC; a mismatch is noted as damage (older files have none)."""
    out = {k: v for k, v in values.items() if k != "crc32"}
    if "crc32" in values and values["crc32"] != _metadata_crc(values):
        damage.append(f"the {name} metadata fails its CRC")
    return out


# -- reading ------------------------------------------------------------------------------
@dataclass
class Recording:
    """A recording read back: metadata, the decoded messages of every channel, and what was
    left out because it was damaged (``damage``: one line each; ``lost``: the session time
    ranges, s, with no messages because of it)."""

    path: Path
    metadata: dict[str, dict[str, str]]
    channels: dict[str, dict[str, str]]  # topic -> channel metadata
    messages: dict[str, list[tuple[int, int, dict[str, Any]]]]  # topic -> (log, publish, obj)
    truncated: bool
    end_log_ns: int | None  # log time of the last message read
    damage: list[str] = field(default_factory=list)
    lost: list[tuple[float | None, float | None]] = field(default_factory=list)

    @property
    def session(self) -> dict[str, str]:
        return self.metadata.get("interact.session", {})

    def topic(self, name: str) -> list[dict[str, Any]]:
        return [m[2] for m in self.messages.get(name, [])]

    def damage_summary(self) -> str:
        """One line: what is damaged and which time ranges are lost."""
        def t(x: float | None, edge: str) -> str:
            return edge if x is None else f"{x:.3f} s"

        ranges = ", ".join(f"t = {t(a, 'start')} to {t(b, 'end')}" for a, b in self.lost)
        more = f" (and {len(self.damage) - 1} more)" if len(self.damage) > 1 else ""
        return (f"{self.path}: damaged: {self.damage[0]}{more}"
                + (f"; lost: {ranges}" if ranges else ""))

    def check_intact(self, allow_damaged: bool) -> None:
        """Refuse a damaged recording (one line, naming the damage and the time lost) unless
        ``allow_damaged``; then say it on stderr and go on with what is intact."""
        if not self.damage:
            return
        if not allow_damaged:
            raise UserError(f"{self.damage_summary()}; the rest is intact: rerun with "
                            "--allow-damaged to use it")
        print(f"interact: warning: {self.damage_summary()}; using the rest", file=sys.stderr)


def iter_records(path: str | Path) -> Iterator[tuple[Any, bool]]:
    """(record, False) for every intact record (see :mod:`interact.mcapscan`), then
    (None, True) if the file was cut short."""
    report = ScanReport()
    for rec in scan(str(path), report):
        yield rec, False
    if report.truncated:
        yield None, True


def read_recording(path: str | Path, topics: set[str] | None = None) -> Recording:
    """Read a recording, also one cut short by SIGKILL or a full disk (``truncated``) or one
    with damaged chunks (left out, and said in ``damage`` and ``lost``)."""
    p = Path(path)
    report = ScanReport()
    chans: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    meta: dict[str, dict[str, str]] = {}
    msgs: dict[str, list[tuple[int, int, dict[str, Any]]]] = {}
    last: int | None = None
    offset_ns: int | None = None  # log time minus session time, from any message with "t"
    bad_meta: list[str] = []
    for rec in scan(str(p), report):
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            chans[rec.id] = rec
            msgs.setdefault(rec.topic, [])
        elif isinstance(rec, Metadata):
            meta[rec.name] = _unsealed(rec.name, dict(rec.metadata), bad_meta)
        elif isinstance(rec, Message):
            ch = chans.get(rec.channel_id)
            if ch is None or (topics is not None and ch.topic not in topics):
                continue
            schema = schemas.get(ch.schema_id)
            try:
                objs = messages_of(ch.topic, ch.message_encoding, rec.data,
                                   schema.data if schema else None)
            except ValueError:
                continue
            if offset_ns is None and objs and isinstance(objs[0].get("t"), int | float):
                offset_ns = rec.log_time - round(objs[0]["t"] * 1e9)
            msgs[ch.topic].extend((rec.log_time, rec.publish_time, obj) for obj in objs)
            last = rec.log_time if last is None else max(last, rec.log_time)
    if "interact.session" not in meta:
        raise UserError(f"{p}: not an interact recording (no interact.session metadata)"
                        + ("; it is damaged: " + report.damage[0].what if report.damage
                           else ""))
    channels = {c.topic: dict(c.metadata) for c in chans.values()}

    def session_s(ns: int | None) -> float | None:
        return None if ns is None or offset_ns is None else (ns - offset_ns) * 1e-9

    lost = [(session_s(d.after_ns), session_s(d.before_ns)) for d in report.damage if d.chunk]
    return Recording(p, meta, channels, msgs, report.truncated, last,
                     bad_meta + [d.what for d in report.damage], lost)
