"""MCAP records read defensively, for :mod:`interact.recorder`.

Every chunk's CRC is checked before its records are used; a chunk that fails (or does not
decompress) is skipped and noted as :class:`Damage`, and reading goes on. When the record
structure itself is broken (a length that cannot be right), the next intact chunk is found
again, through the file's chunk index when its summary is intact, else by scanning for one.
The data section's CRC, when the file has one, covers what chunks do not (the metadata). A
file cut short (SIGKILL, a full disk) is not damage: it is read up to its last whole record
and marked ``truncated``, as before.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.records import Channel, ChunkIndex, Header, Message, Metadata, Schema

from common.errors import UserError

MAGIC = b"\x89MCAP0\r\n"
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, CHUNK_INDEX = 0x01, 0x02, 0x03, 0x04, 0x05, \
    0x06, 0x08
METADATA, DATA_END = 0x0C, 0x0F
KNOWN_OPCODES = frozenset(range(0x01, 0x11))
MAX_RECORD = 1 << 30  # bytes: our chunks are ~1 MiB; a longer record is a damaged length
_FOOTER_LEN = 1 + 8 + 8 + 8 + 4
_READERS = {HEADER: Header.read, METADATA: Metadata.read}
_IN_CHUNK = {SCHEMA: Schema.read, CHANNEL: Channel.read}


@dataclass
class Damage:
    """Something in the file that could not be trusted and was left out."""

    offset: int  # byte offset in the file
    what: str  # one line: what is wrong there
    chunk: bool  # a chunk of messages was lost (else: records outside chunks)
    # the log time range lost: the chunk's first and last message, from the file's summary,
    # or (no intact summary) the last good message before it and the first good one after
    after_ns: int | None = None
    before_ns: int | None = None
    end_offset: int | None = None  # unreadable structure: where intact records resume


@dataclass
class ScanReport:
    """Filled in while :func:`scan` runs: what was damaged, whether the file was cut short."""

    damage: list[Damage] = field(default_factory=list)
    truncated: bool = False
    finished: bool = False  # the data section ended (DataEnd seen)
    last_ns: int | None = None  # log time of the last good message so far


def scan(path: str, report: ScanReport) -> Iterator[Any]:
    """Header, Metadata, Schema, Channel and Message records that can be trusted, in file
    order; everything left out goes to ``report``."""
    try:
        f = open(path, "rb")  # noqa: SIM115 - closed in the finally of this generator
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        size = os.fstat(f.fileno()).st_size
        if f.read(8) != MAGIC:
            raise UserError(f"{path}: not an MCAP file")
        yield from _records(f, size, report)
    finally:
        f.close()


def _records(f: BinaryIO, size: int, report: ScanReport) -> Iterator[Any]:
    crc = zlib.crc32(MAGIC)
    crc_ok = True  # the running data-section CRC covers every byte so far
    index = _chunk_index(f, size)  # the summary's chunks (offset, first, last log time)
    offsets = [c[0] for c in index]
    times = {offset: (first, last) for offset, first, last in index}
    read_ok: set[int] = set()  # offsets of the chunks whose records were used
    pos = 8
    pending: list[Damage] = []  # damage still waiting for the next good message's time
    while True:
        f.seek(pos)
        head = f.read(9)
        if len(head) < 9:
            report.truncated = not report.finished
            break
        op, length = struct.unpack("<BQ", head)
        end = pos + 9 + length
        if op not in KNOWN_OPCODES or length > MAX_RECORD or end > size:
            nxt = _next_chunk(f, pos + 1, size, offsets)
            if nxt is None and op in KNOWN_OPCODES and end > size and not index:
                report.truncated = True  # the last record was being written: cut short
                break
            d = Damage(pos, f"unreadable records from byte {pos}" + (
                " to the end" if nxt is None else f" to byte {nxt}"), chunk=True,
                after_ns=report.last_ns, end_offset=size if nxt is None else nxt)
            report.damage.append(d)
            pending.append(d)
            crc_ok = False
            if nxt is None:
                break
            pos = nxt
            continue
        body = f.read(length)
        if op == DATA_END:  # its CRC covers every byte before it
            report.finished = True
            stored = struct.unpack("<I", body[:4])[0] if len(body) >= 4 else 0
            if stored and crc_ok and stored != crc and not report.damage:
                report.damage.append(Damage(pos, "the file fails its data CRC outside the "
                                                 "message chunks (metadata or indexes)", False))
            break
        crc = zlib.crc32(body, zlib.crc32(head, crc))
        start, pos = pos, end
        if op == FOOTER:
            break
        if op == CHUNK:
            records, why = _chunk_records(body)
            if why:
                d = Damage(start, f"the chunk at byte {start} {why}", chunk=True,
                           after_ns=report.last_ns)
                if start in times:  # its own first and last log time, from the summary
                    d.after_ns, d.before_ns = times[start]
                else:  # no intact summary: the good messages around it bound the loss
                    pending.append(d)
                report.damage.append(d)
                continue
            read_ok.add(start)
            for rec in records:
                if isinstance(rec, Message):
                    for d in pending:
                        d.before_ns = rec.log_time
                    pending.clear()
                    report.last_ns = rec.log_time if report.last_ns is None else \
                        max(report.last_ns, rec.log_time)
                yield rec
        elif op in _READERS:
            try:
                yield _READERS[op](ReadDataStream(io.BytesIO(body)))
            except Exception:  # noqa: BLE001 - any parse failure of an unchecked record
                report.damage.append(Damage(start, f"an unreadable record (opcode {op:#04x}) "
                                                   f"at byte {start}", False))
    seen = {d.offset for d in report.damage}
    spans = [(d.offset, d.end_offset) for d in report.damage if d.end_offset is not None]
    for offset, first, last in index:  # chunks the index lists that were never read
        if offset in read_ok or offset in seen or any(a <= offset < b for a, b in spans):
            continue
        if report.finished:
            report.damage.append(Damage(offset, f"the chunk at byte {offset} (in the file's "
                                                    "index) could not be found in the data",
                                        True, first, last))


def _chunk_records(body: bytes) -> tuple[list[Any], str]:
    """The records of a chunk if it decompresses and matches its CRC, else why not."""
    try:
        s = ReadDataStream(io.BytesIO(body))
        s.read8(), s.read8()  # message start and end time: from its messages instead
        usize, ucrc = s.read8(), s.read4()
        compression = s.read(s.read4()).decode("ascii")
        data = s.read(s.read8())
    except Exception:  # noqa: BLE001
        return [], "is unreadable"
    try:
        if compression == "lz4":
            import lz4.frame

            data = lz4.frame.decompress(data)
        elif compression == "zstd":
            import zstandard

            data = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        elif compression:
            return [], f"has an unknown compression {compression!r}"
    except Exception:  # noqa: BLE001 - a damaged stream fails in the codec
        return [], "does not decompress"
    if len(data) != usize or (ucrc and zlib.crc32(data) != ucrc):
        return [], "fails its CRC"
    out = []
    s = ReadDataStream(io.BytesIO(data))
    try:
        while s.count < len(data):
            op, length = s.read1(), s.read8()
            if op == MESSAGE:
                out.append(Message.read(s, length))
            elif op in _IN_CHUNK:
                out.append(_IN_CHUNK[op](s))
            else:
                s.read(length)
    except Exception:  # noqa: BLE001 - a CRC collision or a writer bug: still not trusted
        return [], "holds unreadable records"
    return out, ""


def _chunk_index(f: BinaryIO, size: int) -> list[tuple[int, int, int]]:
    """(offset, first and last message log time) of every chunk, from the summary section
    if the file has an intact one (its CRC checked), else []."""
    if size < 8 + _FOOTER_LEN + 8:
        return []
    f.seek(size - 8 - _FOOTER_LEN)
    tail = f.read(_FOOTER_LEN + 8)
    if tail[-8:] != MAGIC or tail[0] != FOOTER:
        return []
    summary_start, summary_offset_start, summary_crc = struct.unpack("<QQI", tail[9:29])
    footer_start = size - 8 - _FOOTER_LEN
    if not 8 < summary_start < footer_start:
        return []
    f.seek(summary_start)
    summary = f.read(footer_start - summary_start)
    if summary_crc and zlib.crc32(tail[:25], zlib.crc32(summary)) != summary_crc:
        return []
    offsets = []
    s = ReadDataStream(io.BytesIO(summary))
    try:
        while s.count < len(summary):
            op, length = s.read1(), s.read8()
            if op == CHUNK_INDEX:
                c = ChunkIndex.read(s)
                offsets.append((c.chunk_start_offset, c.message_start_time,
                                c.message_end_time))
            else:
                s.read(length)
    except Exception:  # noqa: BLE001
        return []
    return sorted(offsets)


def _next_chunk(f: BinaryIO, start: int, size: int, index: list[int]) -> int | None:
    """The offset of the next intact chunk at or after ``start``: from the index, else by
    scanning the bytes for a chunk record that decompresses and passes its CRC."""
    candidates = [o for o in index if o >= start] if index else None
    if candidates is not None:
        for o in candidates:
            if _intact_chunk_at(f, o, size):
                return o
        return None
    block = 1 << 20
    pos = start
    while pos < size:
        f.seek(pos)
        buf = f.read(block + 64)
        k = buf.find(bytes([CHUNK]))
        while k != -1 and k < block:
            if _intact_chunk_at(f, pos + k, size):
                return pos + k
            k = buf.find(bytes([CHUNK]), k + 1)
        pos += block
    return None


def _intact_chunk_at(f: BinaryIO, offset: int, size: int) -> bool:
    f.seek(offset)
    head = f.read(9 + 8 + 8 + 8 + 4 + 4 + 4)  # up to the compression name
    if len(head) < 45 or head[0] != CHUNK:
        return False
    length = struct.unpack("<Q", head[1:9])[0]
    if length > MAX_RECORD or offset + 9 + length > size:
        return False
    name_len = struct.unpack("<I", head[37:41])[0]
    if name_len > 8 or head[41:41 + name_len] not in (b"lz4", b"zstd", b""):
        return False
    f.seek(offset + 9)
    return not _chunk_records(f.read(length))[1]
