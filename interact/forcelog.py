"""CSV force logs from elsewhere: a header with ``t`` and ``fx,fy,fz`` (optional ``tx,ty,tz``
and the application point ``px,py,pz``), one row per sample, in the units and under the column
names that :class:`CsvOptions` gives. A row that cannot be read is reported with its line
number; nothing half-read is returned. :mod:`interact.replay` turns a log into a replay
device."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from common.errors import UserError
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


@dataclass(frozen=True)
class ForceLog:
    """A force log read: times (s), forces (N) and torques (N·m) in ``opts.frame``, and the
    points (m, ``opts.point_frame``) when the log has them."""

    t: np.ndarray  # (S,)
    force: np.ndarray  # (S, 3)
    torque: np.ndarray  # (S, 3)
    point: np.ndarray | None  # (S, 3)
    has_torque: bool


def read_force_log(path: str | Path, opts: CsvOptions) -> ForceLog:
    """Read and check a CSV force log; a bad row is a UserError naming its line."""
    p = Path(path)
    unknown = sorted(set(opts.columns) - set(CSV_COLUMNS))
    if unknown:
        raise UserError(f"--columns: unknown column {unknown[0]!r} (ours: "
                        f"{', '.join(CSV_COLUMNS)})")
    bad_units = sorted(set(opts.units) - {"time", "force", "torque", "length"})
    if bad_units:
        raise UserError(f"--units: unknown quantity {bad_units[0]!r} (time, force, torque, "
                        "length)")
    k_t = _unit(opts.units, "time", _TIME_UNITS)
    k_f = _unit(opts.units, "force", _FORCE_UNITS)
    k_tq = _unit(opts.units, "torque", _TORQUE_UNITS)
    k_l = _unit(opts.units, "length", _LENGTH_UNITS)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    lines = text.splitlines()
    # skip leading comment lines (#...) but keep line numbers right
    first = next((k for k, ln in enumerate(lines) if ln.strip() and not ln.startswith("#")),
                 None)
    if first is None:
        raise UserError(f"{p}: empty file, expected a header with t,fx,fy,fz")
    delim = opts.delimiter or next((d for d in (",", ";", "\t") if d in lines[first]), ",")
    reader = csv.reader(lines[first:], delimiter=delim)
    header = [h.strip() for h in next(reader)]
    name_of = {c: opts.columns.get(c, c) for c in CSV_COLUMNS}
    col = {c: header.index(name_of[c]) for c in CSV_COLUMNS if name_of[c] in header}
    missing = [name_of[c] for c in ("t", "fx", "fy", "fz") if c not in col]
    if missing:
        raise UserError(f"{p}: line {first + 1}: header lacks column(s) {', '.join(missing)} "
                        f"(has: {', '.join(header)}); map names with --columns")
    for group in (("tx", "ty", "tz"), ("px", "py", "pz")):
        present = [c for c in group if c in col]
        if present and len(present) != 3:
            raise UserError(f"{p}: line {first + 1}: give all of "
                            f"{', '.join(name_of[c] for c in group)} or none")
    rows: list[list[float]] = []
    used = [c for c in CSV_COLUMNS if c in col]
    for lineno, row in enumerate(reader, start=first + 2):
        if not row or all(not x.strip() for x in row) or row[0].startswith("#"):
            continue
        if len(row) != len(header):
            raise UserError(f"{p}: line {lineno}: {len(row)} fields, the header has "
                            f"{len(header)}")
        vals = []
        for c in used:
            cell = row[col[c]].strip()
            try:
                v = float(cell)
            except ValueError:
                raise UserError(f"{p}: line {lineno}: column {name_of[c]}: {cell!r} is not a "
                                "number") from None
            if not math.isfinite(v):
                raise UserError(f"{p}: line {lineno}: column {name_of[c]}: {cell!r} is not "
                                "finite")
            vals.append(v)
        if rows and vals[0] < rows[-1][0]:
            raise UserError(f"{p}: line {lineno}: t = {row[col['t']].strip()} goes back in time "
                            "(rows must be in time order)")
        rows.append(vals)
    if not rows:
        raise UserError(f"{p}: no data rows after the header")
    a = np.array(rows)
    t = a[:, 0] * k_t
    if opts.t0 == "first":
        t = t - t[0]
    elif t[0] < 0:
        raise UserError(f"{p}: line {first + 2}: t is negative (use --t0 first to start at 0)")
    idx = {c: used.index(c) for c in used}
    force = a[:, [idx["fx"], idx["fy"], idx["fz"]]] * k_f
    torque = (a[:, [idx["tx"], idx["ty"], idx["tz"]]] * k_tq if "tx" in idx
              else np.zeros_like(force))
    point = a[:, [idx["px"], idx["py"], idx["pz"]]] * k_l if "px" in idx else None
    return ForceLog(t, force, torque, point, "tx" in idx)
