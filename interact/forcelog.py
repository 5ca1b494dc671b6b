"""CSV force logs from elsewhere: a header with ``t`` and ``fx,fy,fz`` (optional ``tx,ty,tz``
and the application point ``px,py,pz``), one row per sample, in the units and under the column
names that :class:`CsvOptions` gives. A row that cannot be read is reported with its line
number, and the replay refuses before anything runs.

Logs are streamed, never held: :func:`scan_force_log` checks the rows a replay will use in
one pass (a few kB of memory for any size; with an end time, only the rows up to it), and
:class:`ForceLogFeed` is the replay's device, which reads the rows again in chunks as the
simulated clock reaches them. :mod:`interact.replay` plans the replay.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from common.errors import UserError
from common.numbers import parse_floats
from devices.base import Device
from devices.errors import DeviceError
from devices.samples import ForceSample
from interact.router import Route

_TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
_FORCE_UNITS = {"N": 1.0, "kN": 1e3, "mN": 1e-3, "lbf": 4.4482216152605, "kgf": 9.80665,
                "gf": 9.80665e-3}
_TORQUE_UNITS = {"Nm": 1.0, "Nmm": 1e-3, "kNm": 1e3, "lbfin": 0.1129848290276167}
_LENGTH_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "in": 0.0254}
CSV_COLUMNS = ("t", "fx", "fy", "fz", "tx", "ty", "tz", "px", "py", "pz")


@dataclass(frozen=True)
class CsvOptions:
    """How to read a CSV force log.

    ``columns`` maps our names (t, fx.. pz) to the file's header names; ``units`` time (s, ms,
    us, ns), force (N, kN, mN, lbf, kgf, gf), torque (Nm, Nmm, kNm, lbfin), length (m, cm, mm,
    in); ``frame`` the frame of the force (and torque) vectors: world, body (S_r) or heading
    (S_c); ``point_frame`` that of px,py,pz: world (attached to the body where it is when the
    row applies) or body (S_r); ``route`` the character and the default point when the log
    has no px,py,pz; ``t0`` ``file`` (times as given) or ``first`` (the first row at 0).
    """

    columns: dict[str, str] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    frame: str = "world"
    point_frame: str = "world"
    route: Route = field(default_factory=lambda: Route(hold_s=0.0))
    t0: str = "file"
    delimiter: str | None = None


def parse_pairs(text: str, what: str) -> dict[str, str]:
    """``a=b,c=d`` -> {a: b, c: d} (for --columns and --units)."""
    out: dict[str, str] = {}
    for item in filter(None, (x.strip() for x in text.split(","))):
        k, eq, v = item.partition("=")
        if not eq or not k.strip() or not v.strip():
            raise UserError(f"{what} {text!r}: {item!r} is not key=value")
        out[k.strip()] = v.strip()
    return out


def _unit(units: dict[str, str], key: str, table: dict[str, float]) -> float:
    name = units.get(key, next(iter(table)))
    if name not in table:
        raise UserError(f"--units {key}={name}: must be one of {', '.join(table)}")
    return table[name]


CHUNK_ROWS = 4096  # rows parsed at a time: ~0.5 MB of cells, whatever the log's size


@dataclass(frozen=True)
class LogChunk:
    """Consecutive rows of a log: times (s, ``t0`` applied), forces (N), torques (N·m) in
    ``opts.frame``, points (m, ``opts.point_frame``) when the log has them."""

    row0: int  # index of the first row (0 = the first data row)
    t: np.ndarray  # (K,)
    force: np.ndarray  # (K, 3)
    torque: np.ndarray  # (K, 3)
    point: np.ndarray | None  # (K, 3)


@dataclass(frozen=True)
class LogSummary:
    """What a check of the log found: the rows a replay uses and when the last one is."""

    rows: int
    t_last: float
    has_torque: bool


class ForceLogReader:
    """A force log: the header checked at once, the rows streamed in :class:`LogChunk` s."""

    def __init__(self, path: str | Path, opts: CsvOptions) -> None:
        self.path = p = Path(path)
        self.opts = opts
        unknown = sorted(set(opts.columns) - set(CSV_COLUMNS))
        if unknown:
            raise UserError(f"--columns: unknown column {unknown[0]!r} (ours: "
                            f"{', '.join(CSV_COLUMNS)})")
        bad_units = sorted(set(opts.units) - {"time", "force", "torque", "length"})
        if bad_units:
            raise UserError(f"--units: unknown quantity {bad_units[0]!r} (time, force, torque, "
                            "length)")
        self.k_t = _unit(opts.units, "time", _TIME_UNITS)
        self.k_f = _unit(opts.units, "force", _FORCE_UNITS)
        self.k_tq = _unit(opts.units, "torque", _TORQUE_UNITS)
        self.k_l = _unit(opts.units, "length", _LENGTH_UNITS)
        with self._open() as f:
            self.header_line, line = self._header(f)
        self.delim = opts.delimiter or next((d for d in (",", ";", "\t") if d in line), ",")
        header = [h.strip() for h in next(csv.reader([line], delimiter=self.delim))]
        hl = self.header_line
        twice = sorted({h for h in header if header.count(h) > 1})
        if twice:
            raise UserError(f"{p}: line {hl}: column {twice[0]!r} appears more than once")
        self.n_fields = len(header)
        self.name_of = {c: opts.columns.get(c, c) for c in CSV_COLUMNS}
        col = {c: header.index(self.name_of[c]) for c in CSV_COLUMNS if self.name_of[c] in header}
        missing = [self.name_of[c] for c in ("t", "fx", "fy", "fz") if c not in col]
        if missing:
            raise UserError(f"{p}: line {hl}: header lacks column(s) {', '.join(missing)} "
                            f"(has: {', '.join(header)}); map names with --columns")
        for group in (("tx", "ty", "tz"), ("px", "py", "pz")):
            present = [c for c in group if c in col]
            if present and len(present) != 3:
                raise UserError(f"{p}: line {hl}: give all of "
                                f"{', '.join(self.name_of[c] for c in group)} or none")
        self.col = col
        self.has_torque = "tx" in col
        self.has_point = "px" in col

    def _open(self):
        try:
            return self.path.open(encoding="utf-8-sig", newline="")
        except OSError as exc:
            raise UserError(f"{self.path}: cannot read: {exc.strerror}") from None

    def _header(self, f) -> tuple[int, str]:
        """The line number and text of the header: the first line that is neither blank
        nor a ``#`` comment."""
        try:
            for lineno, line in enumerate(f, start=1):
                if line.strip() and not line.startswith("#"):
                    return lineno, line
        except UnicodeDecodeError:
            raise UserError(f"{self.path}: not a text file (a CSV force log is UTF-8 text)"
                            ) from None
        raise UserError(f"{self.path}: empty file, expected a header with t,fx,fy,fz")

    def chunks(self, until_s: float | None = None) -> Iterator[LogChunk]:
        """The rows in order, checked (a bad one is a UserError naming its line); with
        ``until_s``, reading stops after the first chunk that reaches past it."""
        t_prev, t_first, row0 = -math.inf, None, 0
        for rows, lines in self._batches():
            values = self._numbers(rows, lines)
            t = values["t"] * self.k_t
            back = np.flatnonzero(np.diff(np.concatenate(([t_prev], t))) < 0)
            if len(back):
                k = int(back[0])
                raise UserError(f"{self.path}: line {lines[k]}: t = "
                                f"{rows[k][self.col['t']].strip()} goes back in time (rows "
                                "must be in time order)")
            t_prev = float(t[-1])
            if t_first is None:
                t_first = float(t[0])
                if self.opts.t0 != "first" and t_first < 0:
                    raise UserError(f"{self.path}: line {lines[0]}: t is negative (use --t0 "
                                    "first to start at 0)")
            if self.opts.t0 == "first":
                t = t - t_first
            force = _vectors(values, ("fx", "fy", "fz"), self.k_f)
            torque = _vectors(values, ("tx", "ty", "tz"), self.k_tq) if self.has_torque \
                else np.zeros_like(force)
            point = _vectors(values, ("px", "py", "pz"), self.k_l) if self.has_point else None
            yield LogChunk(row0, t, force, torque, point)
            row0 += len(rows)
            if until_s is not None and t[-1] > until_s:
                return

    def _batches(self) -> Iterator[tuple[list[list[str]], list[int]]]:
        """Data rows (blank and ``#`` lines skipped) with their line numbers, up to
        :data:`CHUNK_ROWS` at a time."""
        with self._open() as f:
            for _ in range(self.header_line):
                f.readline()
            reader = csv.reader(f, delimiter=self.delim)
            skip = self.header_line  # reader.line_num counts from after the header
            rows: list[list[str]] = []
            lines: list[int] = []
            try:
                for row in reader:
                    if not row or row[0].startswith("#") or not "".join(row).strip():
                        continue
                    if len(row) != self.n_fields:  # after the rows before it are checked
                        if rows:
                            yield rows, lines
                        raise UserError(f"{self.path}: line {skip + reader.line_num}: {len(row)} "
                                        f"fields, the header has {self.n_fields}")
                    rows.append(row)
                    lines.append(skip + reader.line_num)
                    if len(rows) == CHUNK_ROWS:
                        yield rows, lines
                        rows, lines = [], []
            except (UnicodeDecodeError, csv.Error) as exc:
                raise UserError(f"{self.path}: line {skip + reader.line_num + 1}: cannot be read "
                                f"({exc})") from None
            if rows:
                yield rows, lines

    def _numbers(self, rows: list[list[str]], lines: list[int]) -> dict[str, np.ndarray]:
        """Each column the log has, as finite floats (decimal literals only: ``1_0`` is not
        ten)."""
        out, errors = {}, []
        for c, j in self.col.items():
            cells = [row[j] for row in rows]
            try:
                v = parse_floats(cells)
            except ValueError as exc:
                k = exc.args[1]
                errors.append((k, j, f"column {self.name_of[c]}: {cells[k].strip()!r} is not "
                                     "a number"))
                continue
            bad = np.flatnonzero(~np.isfinite(v))
            if len(bad):
                k = int(bad[0])
                errors.append((k, j, f"column {self.name_of[c]}: {cells[k].strip()!r} is not "
                                     "finite"))
            out[c] = v
        if errors:  # the first bad cell, in reading order
            k, _, message = min(errors)
            raise UserError(f"{self.path}: line {lines[k]}: {message}")
        return out


def _vectors(values: dict[str, np.ndarray], names: tuple[str, str, str], k: float
             ) -> np.ndarray:
    return np.column_stack([values[c] for c in names]) * k


def scan_force_log(path: str | Path, opts: CsvOptions, until_s: float | None = None
                   ) -> LogSummary:
    """Check every row a replay up to ``until_s`` (None: the whole log) will apply, in one
    streaming pass; a log without rows is refused."""
    reader = ForceLogReader(path, opts)
    rows, t_last = 0, 0.0
    for chunk in reader.chunks(until_s):
        keep = chunk.t <= until_s if until_s is not None else slice(None)
        rows += len(chunk.t[keep])
        t_last = float(chunk.t[keep][-1]) if len(chunk.t[keep]) else t_last
    if rows == 0:
        raise UserError(f"{path}: no data rows after the header" if until_s is None else
                        f"{path}: no data rows before t = {until_s:g} s")
    return LogSummary(rows, t_last, reader.has_torque)


@dataclass(frozen=True)
class ForceLogFeed:
    """A force log as a replay device (picklable, for SessionProcess): each row one
    :class:`ForceSample`, due at its time, read as the clock reaches it."""

    path: str
    opts: CsvOptions
    until_s: float | None = None

    @property
    def url(self) -> str:
        return f"csv://{self.path}"

    def __call__(self, clock: Any) -> ForceLogDevice:
        return ForceLogDevice(self, clock)


class ForceLogDevice(Device):
    """Delivers a :class:`ForceLogFeed` on the session's simulated clock, a chunk of rows in
    memory at a time."""

    scheme = "csv"
    description = "a CSV force log, each row held until the next"

    def __init__(self, feed: ForceLogFeed, clock: Any) -> None:
        super().__init__(feed.url, clock=clock, name=feed.url, url=feed.url,
                         queue_size=1 << 16)
        self.feed = feed
        self.info.driver = "csv"
        self.info.model = Path(feed.path).name
        self._chunks: Iterator[LogChunk] | None = None
        self._chunk: LogChunk | None = None
        self._due = np.zeros(0, np.int64)
        self._k = 0
        self._done = False

    def _connect(self) -> None:
        self._chunks = ForceLogReader(self.feed.path, self.feed.opts).chunks(self.feed.until_s)
        self._chunk, self._k, self._done = None, 0, False

    def _uses_thread(self) -> bool:
        return False

    def _next_chunk(self) -> bool:
        try:
            self._chunk = next(self._chunks)
        except StopIteration:
            self._done = True
            return False
        except UserError as exc:  # the file changed since it was checked
            self._done = True
            raise DeviceError(str(exc)) from None
        self._due = np.round(self._chunk.t * 1e9).astype(np.int64)
        self._k = 0
        return True

    def _pump(self) -> None:
        if not self.is_open or self._done:
            return
        now = self.clock.now_ns()
        key = "point_world" if self.feed.opts.point_frame == "world" else "point_body"
        out = []
        while True:
            if (self._chunk is None or self._k >= len(self._due)) and not self._next_chunk():
                break
            c, k = self._chunk, self._k
            j = int(np.searchsorted(self._due, now, side="right"))
            for i in range(k, j):
                row = c.row0 + i
                extras: dict[str, Any] = {"row": row}
                if c.point is not None:
                    extras[key] = c.point[i].tolist()
                out.append(ForceSample(t_arrival_ns=int(self._due[i]), t_device=float(c.t[i]),
                                       seq=row + 1, force=c.force[i].copy(),
                                       torque=c.torque[i].copy(), extras=extras))
            self._k = max(k, j)
            if self._k < len(self._due):
                break
        self._deliver(out)

    @property
    def finished(self) -> bool:
        return self._done
