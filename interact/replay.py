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
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from common.errors import UserError
from devices.base import Device, DeviceEvent, DeviceSpec
from interact.channels import events as event_channel
from interact.channels import samples as sample_channel
from interact.channels.samples import sample
from interact.forcelog import CsvOptions, ForceLogFeed, scan_force_log
from interact.recorder import FORMAT, Recording, read_recording
from interact.router import Route
from interact.session_config import DeviceEntry, load_session_config
from sim.config import SimConfig
from sim.coupling import CouplingConfig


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
    events = rec.topic(event_channel.CHANNEL.topic)
    entries = []
    for d in devs:
        i = int(d["index"])
        samples = rec.topic(sample_channel.CHANNEL.topic_of(i))
        due = np.array([int(s["tick"]) * dt_ns for s in samples], np.int64)
        if len(due) and np.any(np.diff(due) < 0):
            order = np.argsort(due, kind="stable")
            samples = [samples[k] for k in order]
            due = due[order]
        evs = [(int(e["tick"]) * dt_ns, e["kind"], e.get("message", ""))
               for e in event_channel.of_device(events, i)]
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
    commands = event_channel.commands(events)
    end = rec.metadata.get("interact.end")
    if end and "ticks" in end:
        ticks = int(end["ticks"])
    else:  # cut short (SIGKILL): up to the last tick that left a trace
        ticks = 1 + max((int(m[2].get("tick", 0)) for msgs in rec.messages.values()
                         for m in msgs), default=-1)
    return ReplayPlan(cfg, n, entries, ticks, commands, f"replay of {path}", rec)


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
