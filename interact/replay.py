"""Replay: recorded device samples fed back into a fresh world, through the same session code.

A replay is a session whose devices are :class:`ReplayDevice` s: each hands the loop, at every
tick, the samples (and connection events) that the recorded session's loop consumed at that
tick. The router, the world and the recorder are the live ones, so replaying one of our MCAP
recordings on the simulated clock reproduces the recorded session exactly: the same forces in
the same ticks give the same trajectory, bit for bit, on the same build (MuJoCo is
deterministic); on another build or machine expect agreement to floating-point round-off.

A CSV force log from elsewhere (read by :mod:`interact.forcelog`) becomes one replay device:
each row is one sample, held until the next.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from common.configfile import Section
from common.errors import UserError
from devices.base import Device, DeviceEvent, DeviceSpec
from interact.channels import events as event_channel
from interact.channels import samples as sample_channel
from interact.channels import state as state_channel
from interact.channels.samples import sample
from interact.forcelog import CsvOptions, ForceLogFeed, scan_force_log
from interact.recorder import FORMATS, Recording, read_recording
from interact.router import Route
from interact.session_config import DeviceEntry, load_session_config
from sim.config import SimConfig
from sim.coupling import CouplingConfig, coupling_config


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
            self._deliver([sample(d) for d in f.samples[self._k:j]])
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


def plan_from_mcap(path: str | Path, allow_damaged: bool = False) -> ReplayPlan:
    """The replay of one of our recordings; a damaged one is refused unless
    ``allow_damaged``."""
    rec = read_recording(path)
    rec.check_intact(allow_damaged)
    meta = recorded_session(rec)
    dt, n = meta.dt, meta.characters
    cfg, _, _ = load_session_config(None, rec.session.get("config_toml", ""),
                                    origin=f"{path} (recorded config)")
    cfg = replace(cfg, world=replace(cfg.world, dt=dt))
    dt_ns = round(dt * 1e9)
    events = rec.topic(event_channel.CHANNEL.topic)
    entries = []
    for d in meta.devices:
        i = d.index
        samples = rec.topic(sample_channel.CHANNEL.topic_of(i))
        due = np.array([int(s["tick"]) * dt_ns for s in samples], np.int64)
        if len(due) and np.any(np.diff(due) < 0):
            order = np.argsort(due, kind="stable")
            samples = [samples[k] for k in order]
            due = due[order]
        evs = [(int(e["tick"]) * dt_ns, e["kind"], e.get("message", ""))
               for e in event_channel.of_device(events, i)]
        feed = ReplayFeed(name=d.name, url=d.url, kind=d.kind, samples=samples, due_ns=due,
                          events=evs, info=d.info)
        entries.append(DeviceEntry(d.url, d.route, feed=feed, coupling=d.coupling,
                                   armed_by=d.armed_by))
    commands = event_channel.commands(events)
    return ReplayPlan(cfg, n, entries, meta.ticks, commands, f"replay of {path}", rec)


MAX_CHARACTERS = 10_000  # a recording claiming more is damaged or crafted, not a session
_KINDS = ("force", "pose", "handle")
_SPEC_KEYS = {f.name for f in fields(DeviceSpec)}


@dataclass(frozen=True)
class RecordedDevice:
    """One device of a recording's metadata, checked."""

    index: int
    url: str
    name: str
    kind: str
    route: Route
    coupling: CouplingConfig | None
    armed_by: str | None
    info: dict[str, Any]


@dataclass(frozen=True)
class RecordedSession:
    """What a replay takes from ``interact.session`` / ``interact.end``, checked."""

    dt: float
    characters: int
    devices: list[RecordedDevice]
    ticks: int


def recorded_session(rec: Recording) -> RecordedSession:
    """A recording's metadata, read like a config file: a missing key, a value out of range
    or of the wrong type, an unknown route key is one line naming it (``X.mcap:
    [interact.session] dt = 0.0: must be >= 1e-05``); the claims it makes are held against
    its messages (characters against /characters/state, the end tick against the last
    message), so a crafted file can neither divide by zero nor run for ever."""
    origin = str(rec.path)
    meta = rec.session
    if meta.get("format") not in FORMATS:
        raise UserError(f"{origin}: recorded by another version of interact (format "
                        f"{meta.get('format')!r}; this one reads {', '.join(FORMATS)})")
    sec = Section({k: _metadata_value(origin, k, meta.get(k)) for k in ("dt", "characters",
                                                                     "devices") if k in meta},
                  origin, "interact.session")
    dt = sec.float("dt", min=1e-5, max=0.02)
    n = sec.int("characters", min=1, max=MAX_CHARACTERS)
    states = rec.topic(state_channel.CHANNEL.topic)
    if states and len(states[0].get("characters", [])) != n:
        raise sec.error("characters", f"the recording's {state_channel.CHANNEL.topic} has "
                                      f"{len(states[0].get('characters', []))}")
    devs = sec.data.get("devices")
    if not isinstance(devs, list) or not all(isinstance(d, dict) for d in devs):
        raise sec.error("devices", "must be a JSON list of device tables")
    devices = [_recorded_device(Section(d, origin, f"interact.session devices[{i}]"), i,
                                len(devs), n) for i, d in enumerate(devs)]
    last_tick = max((int(m[2]["tick"]) for msgs in rec.messages.values() for m in msgs
                     if isinstance(m[2].get("tick"), int)), default=-1)
    end = rec.metadata.get("interact.end") or {}
    if "ticks" in end:
        esec = Section({"ticks": _metadata_value(origin, "ticks", end["ticks"])}, origin,
                       "interact.end")
        ticks = esec.int("ticks", min=0, max=last_tick + 1 + round(1.0 / dt))
    else:  # cut short (SIGKILL): up to the last tick that left a trace
        ticks = last_tick + 1
    return RecordedSession(dt, n, devices, ticks)


def _metadata_value(origin: str, key: str, text: str | None) -> Any:
    """A metadata string as the value it encodes (JSON: numbers, lists, tables)."""
    try:
        return json.loads(text) if text is not None else None
    except (TypeError, ValueError):
        raise UserError(f"{origin}: [interact.session] {key} = {text!r}: not a value "
                        "(damaged metadata?)") from None


def _recorded_device(s: Section, i: int, count: int, n_characters: int) -> RecordedDevice:
    index = s.int("index", min=0, max=count - 1)
    if index != i:
        raise s.error("index", f"must be {i} (devices are listed in order)")
    url = s.str("url")
    route_d = s.data.get("route", {})
    if not isinstance(route_d, dict):
        raise s.error("route", "must be a table")
    route = Route.from_mapping(route_d, s.where("route"), n_characters)
    coupling = None
    if s.data.get("coupling"):
        coupling = coupling_config(s.table("coupling"))
    spec = s.data.get("spec") or {}
    if not isinstance(spec, dict) or set(spec) - _SPEC_KEYS:
        raise s.error("spec", f"must be a table of {', '.join(sorted(_SPEC_KEYS))}")
    info = {k: s.data.get(k) for k in ("driver", "model", "serial", "rate_hz")}
    info["spec"] = spec
    armed = s.data.get("armed_by")
    if armed is not None and not isinstance(armed, str):
        raise s.error("armed_by", "must be a command name")
    return RecordedDevice(index, url, s.str("name", url), s.str("kind", "force", choices=_KINDS),
                          route, coupling, armed, info)


# -- CSV force logs -------------------------------------------------------------------------
def plan_from_csv(path: str | Path, cfg: SimConfig, n_characters: int, opts: CsvOptions,
                  tail_s: float = 5.0, until_s: float | None = None) -> ReplayPlan:
    """One replay device that applies each row of the log until the next; ``until_s``: the
    replay ends then, so the rows after it are neither checked nor read."""
    p = Path(path)
    log = scan_force_log(p, opts, until_s)  # every row it will apply, checked, not kept
    route = replace(opts.route, frame=opts.frame, hold_s=0.0,
                    torque=log.has_torque or opts.route.torque)
    if route.character >= n_characters:
        raise UserError(f"--character {route.character}: the world has {n_characters} "
                        "character(s)")
    feed = ForceLogFeed(str(p), opts, until_s)
    return ReplayPlan(cfg, n_characters, [DeviceEntry(feed.url, route, feed=feed)], None, [],
                      f"replay of {p}", None, default_duration=log.t_last + tail_s)
