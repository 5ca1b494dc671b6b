"""Replay: recorded device samples fed back into a fresh world, through the same session code.

A replay is a session whose devices are :class:`ReplayDevice` s: each hands the loop, at every
tick, the samples (and connection events) that the recorded session's loop consumed at that
tick. The router, the world and the recorder are the live ones, so replaying one of our MCAP
recordings on the simulated clock reproduces the recorded session exactly: the same forces in
the same ticks give the same trajectory, bit for bit, on the same build (MuJoCo is
deterministic); on another build or machine expect agreement to floating-point round-off.

A CSV force log from elsewhere becomes one replay device: a header with ``t`` and
``fx,fy,fz`` (optional ``tx,ty,tz`` and the application point ``px,py,pz``), one row per
sample, held until the next row; see :class:`CsvOptions` for units, column names and frames.
A row that cannot be read is reported with its line number and the replay refuses.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from common.errors import UserError
from devices.base import Device, DeviceEvent, DeviceSpec
from devices.samples import ForceSample, HandleSample, PoseSample, Sample
from interact.recorder import FORMAT, Recording, read_recording
from interact.router import Route
from interact.session import DeviceEntry, load_session_config
from sim.config import SimConfig
from sim.coupling import CouplingConfig

_SAMPLE_CLASSES = {"force": ForceSample, "pose": PoseSample, "handle": HandleSample}
_REPLAYED_EVENTS = ("disconnected", "reconnected", "error")


@dataclass
class ReplayFeed:
    """What one replay device will deliver: recorded sample dicts with the loop time (ns)
    at which each is due, and connection events likewise. Picklable (for SessionProcess)."""

    name: str
    url: str
    kind: str
    samples: list[dict[str, Any]]
    due_ns: np.ndarray  # (S,) int64, non-decreasing
    events: list[tuple[int, str, str]] = field(default_factory=list)  # (due_ns, kind, message)
    info: dict[str, Any] = field(default_factory=dict)

    def __call__(self, clock: Any) -> ReplayDevice:
        return ReplayDevice(self, clock)


def sample_from_json(d: dict[str, Any]) -> Sample:
    """Rebuild a sample as the recorded session's loop saw it."""
    kind = d.get("kind", "force")
    cls = _SAMPLE_CLASSES.get(kind)
    if cls is None:
        raise UserError(f"recorded sample of unknown kind {kind!r}")
    kw: dict[str, Any] = {k: np.asarray(d[k], float) for k in cls.VECTORS if k in d}
    if "buttons" in d and kind != "force":
        kw["buttons"] = int(d["buttons"])
    return cls(t_arrival_ns=int(d["t_arrival_ns"]), valid=bool(d["valid"]),
               t_device=d.get("t_device"), seq=int(d.get("seq", 0)),
               extras=dict(d.get("extras") or {}), **kw)


class ReplayDevice(Device):
    """Delivers a :class:`ReplayFeed` on the session's simulated clock."""

    scheme = "replay"
    description = "recorded samples fed back at the loop times that consumed them"

    def __init__(self, feed: ReplayFeed, clock: Any) -> None:
        super().__init__(feed.url, clock=clock, name=feed.name, url=feed.url,
                         queue_size=1 << 20)
        self.kind = feed.kind  # type: ignore[misc]  # per instance: the recorded device's
        self.feed = feed
        for k in ("driver", "model", "serial", "rate_hz"):
            if feed.info.get(k) is not None:
                setattr(self.info, k, feed.info[k])
        if feed.info.get("spec"):  # a handle's limits shape its coupling: the recorded ones
            self.info.spec = DeviceSpec(**{k: tuple(v) if isinstance(v, list) else v
                                           for k, v in feed.info["spec"].items()})
        self._k = 0
        self._e = 0
        self.last_force = np.zeros(3)  # the replay's own (recomputed) command to a handle

    def _connect(self) -> None:
        self._k = self._e = 0

    def _uses_thread(self) -> bool:
        return False

    def _send_force(self, force: np.ndarray) -> None:
        self.last_force = np.asarray(force, float).copy()

    def _pump(self) -> None:
        if not self.is_open:
            return
        now = self.clock.now_ns()
        f = self.feed
        j = int(np.searchsorted(f.due_ns, now, side="right"))
        if j > self._k:
            self._deliver([sample_from_json(d) for d in f.samples[self._k:j]])
            self._k = j
        while self._e < len(f.events) and f.events[self._e][0] <= now:
            t_ns, kind, message = f.events[self._e]
            self._events.append(DeviceEvent(t_ns, kind, message))
            self.connected = kind != "disconnected" and kind != "error"
            self._e += 1

    @property
    def finished(self) -> bool:
        return self._k >= len(self.feed.samples) and self._e >= len(self.feed.events)


# -- our own recordings ---------------------------------------------------------------------
@dataclass
class ReplayPlan:
    """Everything a replay session needs: config, characters, devices, ticks, commands."""

    cfg: SimConfig
    n_characters: int
    devices: list[DeviceEntry]
    ticks: int | None  # None: run for a duration instead
    commands_at: list[tuple[int, str]]
    source: str
    recording: Recording | None = None
    default_duration: float | None = None


def plan_from_mcap(path: str | Path) -> ReplayPlan:
    rec = read_recording(path)
    meta = rec.session
    if meta.get("format") != FORMAT:
        raise UserError(f"{path}: recording format {meta.get('format')!r} is not "
                        f"{FORMAT!r} (made by another version of interact?)")
    try:
        dt = float(meta["dt"])
        n = int(meta["characters"])
        devs = json.loads(meta["devices"])
    except (KeyError, ValueError) as exc:
        raise UserError(f"{path}: damaged interact.session metadata ({exc})") from None
    cfg, _, _ = load_session_config(None, meta.get("config_toml", ""),
                                    origin=f"{path} (recorded config)")
    cfg = replace(cfg, world=replace(cfg.world, dt=dt))
    dt_ns = round(dt * 1e9)
    events = rec.topic("/session/events")
    entries = []
    for d in devs:
        i = int(d["index"])
        samples = rec.topic(f"/devices/{i}/samples")
        due = np.array([int(s["tick"]) * dt_ns for s in samples], np.int64)
        if len(due) and np.any(np.diff(due) < 0):
            order = np.argsort(due, kind="stable")
            samples = [samples[k] for k in order]
            due = due[order]
        evs = [(int(e["tick"]) * dt_ns, e["kind"], e.get("message", "")) for e in events
               if e.get("device") == i and e["kind"] in _REPLAYED_EVENTS]
        route_d = dict(d.get("route", {}))
        if "point" in route_d:
            route_d["point"] = tuple(route_d["point"])
        feed = ReplayFeed(name=d.get("name", d["url"]), url=d["url"], kind=d.get("kind", "force"),
                          samples=samples, due_ns=due, events=evs,
                          info={k: d.get(k) for k in ("driver", "model", "serial", "rate_hz",
                                                      "spec")})
        coupling = None
        if d.get("coupling"):
            cc = dict(d["coupling"])
            cc["offset"] = tuple(cc["offset"])
            coupling = CouplingConfig(**cc)
        entries.append(DeviceEntry(d["url"], Route(**route_d), feed=feed, coupling=coupling,
                                   armed_by=d.get("armed_by")))
    commands = [(int(e["tick"]), e["message"]) for e in events if e["kind"] == "command"]
    end = rec.metadata.get("interact.end")
    if end and "ticks" in end:
        ticks = int(end["ticks"])
    else:  # cut short (SIGKILL): up to the last tick that left a trace
        ticks = 1 + max((int(m[2].get("tick", 0)) for msgs in rec.messages.values()
                         for m in msgs), default=-1)
    return ReplayPlan(cfg, n, entries, ticks, commands, f"replay of {path}", rec)


# -- CSV force logs -------------------------------------------------------------------------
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


def plan_from_csv(path: str | Path, cfg: SimConfig, n_characters: int, opts: CsvOptions,
                  tail_s: float = 5.0) -> ReplayPlan:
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
    due = np.round(t * 1e9).astype(np.int64)
    key = "point_world" if opts.point_frame == "world" else "point_body"
    samples = []
    for k in range(len(a)):
        extras: dict[str, Any] = {"row": k}
        if point is not None:
            extras[key] = point[k].tolist()
        samples.append({"kind": "force", "t_arrival_ns": int(due[k]), "t_device": float(t[k]),
                        "seq": k + 1, "valid": True, "force": force[k].tolist(),
                        "torque": torque[k].tolist(), "extras": extras})
    route = replace(opts.route, frame=opts.frame, hold_s=0.0,
                    torque=bool("tx" in idx) or opts.route.torque)
    if route.character >= n_characters:
        raise UserError(f"--character {route.character}: the world has {n_characters} "
                        "character(s)")
    url = f"csv://{p}"
    feed = ReplayFeed(name=url, url=url, kind="force", samples=samples, due_ns=due,
                      info={"driver": "csv", "model": p.name})
    return ReplayPlan(cfg, n_characters, [DeviceEntry(url, route, feed=feed)], None, [],
                      f"replay of {p}", None, default_duration=float(t[-1]) + tail_s)
