"""A session: devices → router → world, at a fixed step, recorded; live or on a simulated clock.

One :class:`Session` runs the loop in the calling process (``interact run --headless``,
replay, tests, benchmarks); :class:`interact.process.SessionProcess` runs the same session in
a child process. What a session is made of (:class:`SessionOptions`, the config it reads) is
:mod:`interact.session_config`; what it records, :mod:`interact.channels`.

Each loop *tick* (:meth:`Session._tick`): poll every device (everything that arrived, never
blocking), record the samples, hand them to the router (sample-and-hold); run the commands
due; apply the forces, step the world once (``[world] dt``), record what acted and, at
``state_rate_hz``, the characters' state. Ticks are numbered without gaps; a tick is the
unit that replay keys on, so a replay feeds each recorded sample to the tick that consumed it
live and reproduces the session exactly.

Clocks: ``clock="wall"`` stamps samples with ``time.perf_counter_ns`` and paces the ticks in
real time (see interact.loop for the overrun policy); ``clock="sim"`` moves a
:class:`devices.SimClock` by one ``dt`` per tick (mock and replay devices generate their
samples from it, deterministically), either as fast as possible (``speed=None``) or paced at
``speed`` times real time.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import queue as queue_mod
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

import devices
from common.errors import UserError
from common.paths import PartialFile, cannot_write
from devices.base import Device
from devices.errors import DeviceError
from devices.mock import ImpactMock
from devices.samples import Sample
from interact import __version__, channels
from interact.haptics import HapticLink
from interact.last_push import LastPush
from interact.live_config import command_text, read_config_text
from interact.loop import Collector, LoopStats, Pacer, Realtime
from interact.rate import advice, cost_of
from interact.recorder import FORMAT, Recorder
from interact.router import Applied, Router
from interact.session_config import DeviceEntry, SessionOptions, session_coupling
from sim.contacts import Contacts
from sim.coupling import proxies
from sim.state import CharacterState
from sim.world import World

APPLIED, FEEDBACK, STATE, EVENTS, LOOP = (c.CHANNEL.topic for c in (
    channels.applied, channels.feedback, channels.state, channels.events, channels.loop))
COUPLED_KINDS = ("handle", "pose")  # devices that act through a proxy body, not a route
CONTACTS_TICKS = 16  # ticks between the contacts of snapshots (the overlay's ~60 Hz)


@dataclass(eq=False)
class DeviceSlot:
    """One device of the session and what the loop keeps about it."""

    entry: DeviceEntry
    dev: Device | None  # None once a reader error closed it for good
    name: str
    on: bool  # an armed device is off until its command
    handle: int | None = None  # index among the coupled devices (its proxy); None: routed
    down_since: float | None = None  # loop time (s) of a disconnect not yet reconnected
    not_recorded: int = 0  # samples beyond max_samples_per_tick: counted, not applied
    rate_count: int = 0  # samples since the last status
    rate_hz: float = 0.0  # over the last status interval

    @property
    def connected(self) -> bool:
        return bool(self.dev is not None and self.dev.connected)

    @property
    def replayed(self) -> bool:
        return self.entry.feed is not None


@dataclass
class SessionResult:
    ticks: int
    steps: int
    sim_time: float
    wall_s: float
    stop_reason: str
    loop: dict[str, Any]
    devices: list[dict[str, Any]]
    record: str | None
    record_messages: int
    error: str | None = None

    def lines(self) -> list[str]:
        lp = self.loop
        out = [f"{self.ticks} ticks ({self.steps} steps, {self.sim_time:.3f} s simulated) in "
               f"{self.wall_s:.2f} s; stopped: {self.stop_reason}"]
        if lp.get("ticks"):
            out.append(f"loop: period p50 {lp['period_us']['p50']:.0f} us, p99 "
                       f"{lp['period_us']['p99']:.0f} us, max {lp['period_us']['max']:.0f} us;"
                       f" lateness p99 {lp['lateness_us']['p99']:.0f} us; overruns > 1 ms: "
                       f"{lp['overruns']}; dropped ticks: {lp['dropped']}")
        for d in self.devices:
            out.append(f"device {d['index']} {d['name']}: {d['samples']} samples, "
                       f"{d['invalid']} invalid, {d['dropped']} dropped, {d['not_recorded']}"
                       f" not recorded, {d['disconnects']} disconnects, {d['reconnects']} "
                       f"reconnects, applied {d['applied']}")
        if self.record:
            out.append(f"recorded {self.record_messages} messages to {self.record}")
        return out


def versions() -> dict[str, str]:
    import mcap
    import mujoco

    return {"interact": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
            "mcap": getattr(mcap, "__version__", "?"), "python": platform.python_version(),
            "platform": platform.platform()}


class Session:
    """The loop, in the calling process. See the module docstring."""

    def __init__(self, opts: SessionOptions, *, snapshot: Any = None, commands: Any = None,
                 on_sample: Callable[[CharacterState, Applied | None], None] | None = None,
                 on_status: Callable[[dict[str, Any]], None] | None = None,
                 on_tick: Callable[[Session], None] | None = None,
                 on_advice: Callable[[str], None] | None = None) -> None:
        """``on_sample`` sees the state at the trajectory rate (and at the start);
        ``on_status`` the loop status once a second; ``on_tick`` the session each tick;
        ``on_advice`` one line after the first second of a paced session whose ticks cost
        more than its rate holds (interact.rate). ``snapshot``: the shared-memory
        :class:`~interact.loop_snapshot.SnapshotBuffer` the loop writes when a reader asks;
        ``commands``: the parent's command queue, each put counted on ``snapshot``."""
        if opts.clock not in ("wall", "sim"):
            raise ValueError("clock must be 'wall' or 'sim'")
        if opts.clock == "wall" and opts.speed != 1.0:
            raise UserError("the wall clock runs at real time only (use the simulated clock "
                            "for other speeds)")
        self.opts = opts
        self.cfg = opts.sim
        self.snapshot = snapshot
        self.commands = commands
        self.on_sample = on_sample
        self.trajectory: Any = None
        self.trajectory_every = max(1, round(1.0 / (opts.trajectory_rate_hz * opts.sim.world.dt)))
        self.on_status = on_status
        self.on_tick = on_tick
        self.on_advice = on_advice
        self.dt = opts.sim.world.dt
        self.dt_ns = round(self.dt * 1e9)
        self.clock: Any = devices.SimClock(0) if opts.clock == "sim" else devices.WallClock()
        self.slots: list[DeviceSlot] = []
        self.tick = 0
        self.steps = 0
        self.paused = False
        self.stop_reason = ""
        self._stop = threading.Event()
        self.stats = LoopStats(round(self.dt * 1e9 / (opts.speed or 1.0)))
        self.recorder: Recorder | None = None
        self.foxglove: Any = None  # interact.foxglove.FoxgloveServer with --foxglove
        self._fox: Any = None
        self.t0_ns = 0
        self.applied: Applied | None = None
        self._pacer: Pacer | None = None
        self._last_status: dict[str, Any] | None = None
        self._status_shown: dict[str, Any] | None = None
        if commands is not None and snapshot is None:
            raise ValueError("commands come with a snapshot, which counts them")
        self._commands_taken = 0  # commands taken from ``commands``
        self._contacts_due = 0  # the tick from which a snapshot carries the contacts again
        paced = opts.clock == "wall" or opts.speed is not None
        self.realtime = Realtime(fifo=opts.clock == "wall" and opts.loop.realtime) \
            if paced else None
        self.scheduling = "none"
        if self.realtime is not None:  # before the devices: their threads inherit it
            self.scheduling = self.realtime.__enter__().got
        World.load_kernels(self.cfg)
        if opts.record:
            channels.applied.load_kernel()
        try:  # a refused route or world closes what was opened (a handle gets zero force)
            self._open_devices()
            self._setup_coupling()
            self.world = self._new_world()
            self.router = Router(opts.sim.character, opts.n_characters,
                                 [e.route for e in opts.devices], self._default_frames(),
                                 self.dt)
        except BaseException:
            self._close_devices()
            self._leave_realtime()
            raise
        self._commands_at = sorted(opts.commands_at)
        self.last_push = LastPush(opts.n_characters, len(self.slots), self.dt)

    # -- set-up -------------------------------------------------------------------------
    def _open_devices(self) -> None:
        """Open every device (an armed one only when its command comes; a replayed one
        always, it only replays what was recorded)."""
        try:
            for e in self.opts.devices:
                dev = e.feed(self.clock) if e.feed is not None \
                    else devices.create(e.url, clock=self.clock)
                if isinstance(dev, ImpactMock):  # weak/strong mean this session's presets
                    dev.presets = self.cfg.impacts
                if self.clock.simulated and dev.threaded:
                    raise UserError(f"{e.url}: reads real hardware on its own thread; it "
                                    "needs the wall clock (drop --sim-clock)")
                slot = DeviceSlot(e, dev, dev.name, on=e.armed_by is None)
                self.slots.append(slot)
                if e.armed_by is None or slot.replayed:
                    dev.open()
        except BaseException:
            self._close_devices()
            raise

    def _setup_coupling(self) -> None:
        """Handles and pose inputs act through proxies: their order, couplings and link."""
        self.coupled = [i for i, s in enumerate(self.slots)
                        if s.dev is not None and s.dev.kind in COUPLED_KINDS]
        for h, i in enumerate(self.coupled):
            self.slots[i].handle = h
        entries = [self.slots[i].entry for i in self.coupled]
        default = self.opts.coupling
        if default is None and any(e.coupling is None for e in entries):
            default = session_coupling(self.cfg)
        self.couplings = [e.coupling or default for e in entries]
        self.haptics: HapticLink | None = None
        self.coupled_ticks = np.zeros(len(self.coupled), np.int64)
        self._fed_back = np.zeros(len(self.coupled), bool)  # last /forces/feedback nonzero
        self._is_handle = np.array([self.slots[i].dev.kind == "handle" for i in self.coupled],
                                   bool)
        self.feedback = np.zeros((len(self.coupled), 3))  # last force commands

    def _new_world(self) -> World:
        """A fresh world (at the start and on reset), with the handles' proxies and link."""
        if not self.coupled:
            return World(self.cfg, self.opts.n_characters)
        world = World(self.cfg, self.opts.n_characters, proxies=proxies(self.couplings))
        self.haptics = HapticLink(world, [self.slots[i].dev for i in self.coupled],
                                  self.couplings)
        return world

    def _default_frames(self) -> list[str]:
        """A route's frame when it names none: the device's mount target, body or world."""
        return ["body" if s.dev is not None and s.dev.calibration.target == "body" else "world"
                for s in self.slots]

    def _close_devices(self) -> None:
        for s in self.slots:
            if s.dev is not None:
                with contextlib.suppress(Exception):
                    s.dev.close()  # a handle gets zero force first (devices.base)

    def metadata(self) -> dict[str, str]:
        """``interact.session``: what a replay needs to rebuild the session (config,
        devices with their routes, specs and couplings, which command arms which)."""
        devs = []
        for i, s in enumerate(self.slots):
            e, dev, info = s.entry, s.dev, s.dev.info
            route = e.route.as_dict()
            route["frame"] = ("world", "body", "heading")[int(self.router.route_frame[i])]
            d = {"index": i, "url": e.url, "name": s.name, "kind": dev.kind,
                 "driver": info.driver, "port": info.port, "serial": info.serial,
                 "model": info.model, "rate_hz": info.rate_hz, "route": route,
                 "calibration_target": dev.calibration.target, "spec": asdict(info.spec)}
            if s.handle is not None:
                d["coupling"] = asdict(self.couplings[s.handle])
            if e.armed_by is not None:
                d["armed_by"] = e.armed_by
            devs.append(d)
        return {
            "format": FORMAT, "source": self.opts.source, "config_source": self.cfg.source,
            "config_toml": self.cfg.text, "characters": str(self.opts.n_characters),
            "dt": repr(self.dt), "clock": self.opts.clock,
            "speed": "as fast as possible" if self.opts.speed is None else repr(self.opts.speed),
            "devices": json.dumps(devs), "versions": json.dumps(versions()),
            "record": json.dumps(self.opts.rec.__dict__), "loop": json.dumps(
                self.opts.loop.__dict__),
            "argv": json.dumps(self.opts.argv), "started_unix_ns": str(time.time_ns()),
            "pid": str(os.getpid()), "scheduling": self.scheduling,
            "rate": json.dumps({"rate_hz": 1.0 / self.dt, **self.opts.rate_choice}),
        }

    # -- running ------------------------------------------------------------------------
    def stop(self, reason: str = "stopped") -> None:
        if not self._stop.is_set():
            self.stop_reason = reason
        self._stop.set()

    def run(self) -> SessionResult:
        """Run until the duration, ``max_ticks``, a stop command or SIGINT/SIGTERM/SIGHUP.
        The trajectory CSV (``trajectory_out``) appears whole when the session ends without
        an error, else not at all."""
        opts = self.opts
        paced = opts.clock == "wall" or opts.speed is not None
        old_handlers = self._install_signals()
        out = None
        result = None
        try:
            if opts.trajectory_out:
                from sim.trajectory import TrajectoryWriter

                out = PartialFile(opts.trajectory_out, "--out", newline="")
                self.trajectory = TrajectoryWriter(out.file)
            if opts.record:
                self.recorder = Recorder.open(opts.record, self.metadata(),
                                              [s.name for s in self.slots], time.time_ns(),
                                              flush_ms=opts.rec.flush_ms)
            if opts.foxglove:
                from interact.foxglove import FoxgloveServer

                self.foxglove = FoxgloveServer(opts.foxglove)
            result = self._loop(paced)
            if out is not None and result.error is None:
                out, done = None, out
                try:
                    done.commit()
                except UserError as exc:  # the disk filled up at the end
                    result.error = str(exc)
            return result
        finally:
            if out is not None:
                out.discard()
            if self.foxglove is not None:
                self.foxglove.close()
            self._close_devices()
            self._leave_realtime()
            self._restore_signals(old_handlers)

    def _leave_realtime(self) -> None:
        if self.realtime is not None:
            self.realtime.__exit__(None, None, None)
            self.realtime = None

    def _install_signals(self) -> dict[int, Any]:
        if threading.current_thread() is not threading.main_thread():
            return {}
        old = {}
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # HUP: the terminal closed
            old[sig] = signal.signal(sig, lambda s, f: self.stop(signal.Signals(s).name))
        return old

    @staticmethod
    def _restore_signals(old: dict[int, Any]) -> None:
        for sig, h in old.items():
            signal.signal(sig, h)

    def _loop(self, paced: bool) -> SessionResult:
        """Start the clock, run the ticks, end the session (also when a tick failed)."""
        pacer = Pacer(self.stats.period_ns, spin_us=self.opts.loop.spin_us,
                      max_catchup=self.opts.loop.max_catchup) if paced else None
        self._pacer = pacer
        collector = Collector() if pacer is not None else None  # a paced loop's own GC
        error = None
        wall0 = time.perf_counter_ns()
        try:  # a failure from here on still ends the session: GC back on, recording closed
            with collector or contextlib.nullcontext():
                wall0 = self._start_clock(pacer)  # after the collector's first collection
                self._sample_state()
                error = self._run_ticks(pacer, collector, wall0)
        except UserError as exc:  # the world went unstable, an output (--out) failed
            error = str(exc)
            self.stop_reason = "error"
            self._event("error", None, error)
        finally:
            wall_s = (time.perf_counter_ns() - wall0) / 1e9
            result = self._finish(wall_s, error)
        return result

    def _start_clock(self, pacer: Pacer | None) -> int:
        """Tick 0 begins now (its ``perf_counter_ns``, returned): the router's, the pacer's
        and the recording's clocks start here, and the recording says so."""
        wall0 = time.perf_counter_ns()
        live = self.opts.clock == "wall"
        if live:
            self.t0_ns = wall0
        self.router.start(self.t0_ns)
        if pacer is not None:
            pacer.start(wall0)
        if self.recorder is not None:
            self._t0_unix_fix(wall0)
        self._event("started", None, f"{self.opts.source}; scheduling {self.scheduling}",
                    t0_perf_ns=wall0 if live else 0, scheduling=self.scheduling)
        self.stats.update_rate(wall0)
        return wall0

    def _run_ticks(self, pacer: Pacer | None, collector: Collector | None,
                   wall0: int) -> str | None:
        """Tick until the end, a stop or a failed recording (its error, returned)."""
        opts = self.opts
        live = opts.clock == "wall"
        max_ticks = opts.max_ticks
        if opts.duration is not None and not live:
            max_ticks = round(opts.duration / self.dt)
        end_wall = None if (opts.duration is None or not live) else \
            wall0 + round(opts.duration * 1e9)
        state_every = max(1, round(1.0 / (opts.rec.state_rate_hz * self.dt)))
        self._scene_every = max(1, round(1.0 / (opts.rec.scene_rate_hz * self.dt)))
        idle = collector.collect if collector is not None else None
        snapshot, snap_every, next_snapshot = self.snapshot, opts.loop.snapshot_every, 0
        next_status = wall0 + 1_000_000_000
        while not self._stop.is_set():
            if max_ticks is not None and self.tick >= max_ticks:
                self.stop_reason = self.stop_reason or "end"
                break
            if pacer is not None:
                tt = pacer.wait(idle)
                self.stats.record(tt)
                now = tt.start_ns
                if tt.dropped:
                    self._event("overrun", None, f"{tt.dropped} ticks dropped, "
                                f"{tt.lateness_ns / 1e3:.0f} us late")
            else:
                now = time.perf_counter_ns()
            if end_wall is not None and now >= end_wall:
                self.stop_reason = "duration"
                break
            t_loop_ns = (now - wall0) if live else self.tick * self.dt_ns
            self._tick(t_loop_ns, state_every)
            self.tick += 1
            if snapshot is not None and self.tick >= next_snapshot and \
                    snapshot.wanted():  # a reader asked: it waits for this one
                next_snapshot = self.tick + snap_every
                self._publish()
            if self.recorder is not None:
                self.recorder.maybe_flush()
                if self.recorder.error:
                    self.stop_reason = "recording failed"
                    return self.recorder.error
            if now >= next_status:
                next_status = now + 1_000_000_000
                self._status(now, t_loop_ns)
            if self.on_tick is not None:
                self.on_tick(self)
            self.stats.record_work(time.perf_counter_ns() - now,
                                   self.world.mj_step_ns if not self.paused else 0)
        return None

    def _t0_unix_fix(self, wall0: int) -> None:
        """Tie the recording's Unix times to the first tick."""
        assert self.recorder is not None
        self.recorder.t0_unix_ns = time.time_ns() - (time.perf_counter_ns() - wall0)

    # -- one tick -----------------------------------------------------------------------
    def _tick(self, t_loop_ns: int, state_every: int) -> None:
        """Devices, then commands, then (unless paused) the world."""
        tick = self.tick
        if self.clock.simulated:
            self.clock.set_ns(tick * self.dt_ns)
        self._poll_devices(tick, t_loop_ns)
        self._run_commands(tick, t_loop_ns)
        if self.paused:
            self.router.skip()  # a frozen world takes no impulse
        else:
            self._step_world(tick, t_loop_ns, state_every)

    def _poll_devices(self, tick: int, t_loop_ns: int) -> None:
        """Take what every device delivered: record it, hand forces to the router and
        handle samples to the haptic link, report connection events."""
        t_loop = t_loop_ns * 1e-9
        rec = self.recorder
        cap = self.opts.rec.max_samples_per_tick
        for i, slot in enumerate(self.slots):
            dev = slot.dev
            if dev is None or not (slot.on or dev.is_open):
                continue
            try:
                batch = dev.poll()
            except DeviceError as exc:
                self._device_event(i, "error", str(exc), t_loop_ns)
                with contextlib.suppress(Exception):
                    dev.close()
                slot.dev = None
                continue
            if batch:
                slot.rate_count += len(batch)
                if len(batch) > cap:  # the newest: what is applied is what is recorded
                    slot.not_recorded += len(batch) - cap
                    batch = batch[-cap:]
                if rec is not None:
                    self._record_samples(i, batch, tick, t_loop, t_loop_ns)
                if slot.handle is None and slot.on:
                    self.router.consume(i, batch)
            for ev in dev.poll_events():
                self._device_event(i, ev.kind, ev.message, t_loop_ns, ev.t_ns)
            if slot.handle is not None:  # up as the loop saw it (events consumed): replays agree
                self.haptics.feed(slot.handle, batch, slot.on and slot.down_since is None)

    def _run_commands(self, tick: int, t_loop_ns: int) -> None:
        """The parent's commands (when the snapshot's count says it sent some) and the
        replayed ones due at this tick."""
        if self.commands is not None and \
                self.snapshot.commands_sent() != self._commands_taken:
            self._drain_commands(t_loop_ns)
        while self._commands_at and self._commands_at[0][0] <= tick:
            self._command(self._commands_at.pop(0)[1], t_loop_ns)

    def _step_world(self, tick: int, t_loop_ns: int, state_every: int) -> None:
        """Apply the routed forces and the proxies' couplings, step the world once, send the
        handles their forces, record what acted and (at its rate) the state."""
        t_loop = t_loop_ns * 1e-9
        rec = self.recorder
        world = self.world
        applied = self.last_push.step(world, self.router.apply(world, world.kinematics))
        haptics = self.haptics
        forces = haptics.apply() if haptics is not None else None
        world.step()
        self.steps += 1
        if forces is not None:
            haptics.command(forces)
            active = haptics.coupling.active.copy()
            self.coupled_ticks += active
            self._feedback(forces, active, tick, t_loop, t_loop_ns)
        if applied is not None:
            self.applied = applied
            if rec is not None:
                rec.add_row(APPLIED, t_loop_ns, channels.applied.rows(applied, tick, t_loop))
        if self.steps % state_every == 0 and rec is not None:
            rec.add_row(STATE, t_loop_ns, channels.state.rows(world.state(copy=False), tick,
                                                             t_loop, world.contacts()))
        if self.steps % self._scene_every == 0 and rec is not None:
            for topic, msg in self._foxglove_messages(t_loop, rec.t0_unix_ns + t_loop_ns):
                rec.write(topic, t_loop_ns, msg)
        if self.foxglove is not None and self.foxglove.due(t_loop):
            live = self._foxglove_messages(t_loop, time.time_ns())
            live.append((STATE, channels.state.message(world.state(), tick, t_loop)))
            self.foxglove.publish(live)
        if self.steps % self.trajectory_every == 0:
            self._sample_state()

    def _foxglove_messages(self, t_loop: float, stamp_ns: int) -> list[tuple[str, dict]]:
        """Foxglove's view of the world now (interact.foxglove), for the file or the server;
        at ``scene_rate_hz`` / ``LIVE_RATE_HZ``, never per tick."""
        from interact.foxglove import FoxgloveScene

        if self._fox is None or self._fox.world is not self.world:
            radius = self.couplings[0].proxy_radius if self.couplings else 0.03
            self._fox = FoxgloveScene(self.world, self.haptics, radius)
        return self._fox.messages(t_loop, stamp_ns)

    def _feedback(self, forces: np.ndarray, active: np.ndarray, tick: int, t_loop: float,
                  t_loop_ns: int) -> None:
        """Keep and record the handles' force commands: every tick while coupled, and the
        zero that follows a release or a pause."""
        self.feedback = forces
        write = (active | self._fed_back) & self._is_handle
        self._fed_back = active & self._is_handle
        rec = self.recorder
        if rec is None or not write.any():
            return
        proxy, _ = self.haptics.coupling.proxy_state()
        for h in np.flatnonzero(write).tolist():
            rec.add_row(FEEDBACK, t_loop_ns, channels.feedback.row(
                tick, t_loop, self.coupled[h], forces[h].tolist(), proxy[h].tolist(),
                bool(active[h])))

    def _sample_state(self) -> None:
        if self.trajectory is None and self.on_sample is None:
            return
        world = self.world
        state = world.state()
        if self.trajectory is not None:
            try:
                self.trajectory.write(state, world.applied_force, world.applied_point,
                                      world.contacts())
            except OSError as exc:  # a full disk: the session stops, --out is not written
                raise cannot_write(self.opts.trajectory_out, exc, "--out") from None
        if self.on_sample is not None:
            self.on_sample(state, self.applied)

    def _record_samples(self, i: int, batch: list[Sample], tick: int, t_loop: float,
                        t_loop_ns: int) -> None:
        """Write the samples the loop took (replay feeds them to the same tick)."""
        rec = self.recorder
        assert rec is not None
        topic = channels.samples.CHANNEL.topic_of(i)
        t0 = self.t0_ns
        row, extras = channels.samples.row, channels.samples.extras
        for s in batch:
            side = rec.side_index(topic, extras(s)) if s.extras else -1
            rec.add_row(topic, t_loop_ns, row(s, tick, t_loop, t0, side), s.t_arrival_ns - t0)

    # -- events and commands ----------------------------------------------------------------
    def _device_event(self, i: int, kind: str, message: str, t_loop_ns: int,
                      t_ns: int | None = None) -> None:
        slot = self.slots[i]
        t = t_loop_ns * 1e-9
        extra: dict[str, Any] = {}
        if kind in ("disconnected", "error"):
            self._release(i)
            slot.down_since = t
        elif kind == "reconnected" and slot.down_since is not None:
            extra["gap_s"] = round(t - slot.down_since, 6)
            slot.down_since = None
        if t_ns is not None:
            extra["t_event"] = (t_ns - self.t0_ns) * 1e-9
        self._event(kind, i, message, **extra)

    def _release(self, i: int) -> None:
        """Device i no longer acts: its route lets go, or its proxy is released."""
        h = self.slots[i].handle
        if h is None:
            self.router.release(i)
        elif self.haptics is not None:
            self.haptics.coupling.release(h)

    def _event(self, kind: str, device: int | None, message: str = "", **extra: Any) -> None:
        if self.recorder is None:
            return
        t_ns = (time.perf_counter_ns() - self.t0_ns) if self.opts.clock == "wall" \
            else self.tick * self.dt_ns
        self.recorder.write(EVENTS, t_ns, channels.events.message(
            t_ns * 1e-9, self.tick, kind, device, message, **extra))

    def _drain_commands(self, t_loop_ns: int) -> None:
        """Take the commands the parent counted as sent; one still in the queue's pipe
        (its feeder thread is behind) is taken on a later tick."""
        while self._commands_taken != self.snapshot.commands_sent():
            try:
                cmd = self.commands.get_nowait()
            except queue_mod.Empty:
                return
            except (EOFError, OSError):
                self.stop("command queue closed")
                return
            self._commands_taken += 1
            self._command(str(cmd), t_loop_ns)

    def _command(self, cmd: str, t_loop_ns: int) -> None:
        """stop, pause, resume, reset, replay (the last push: interact.last_push), config
        (new settings: interact.live_config) (recorded, so that a replay does the same), and
        ``speed X`` (pacing only: X times real time, e.g. 0.25 for slow motion)."""
        if cmd == "stop":
            self.stop("stop command")
            return
        text = command_text(cmd)
        if text is not None:
            self._reconfigure(cmd, text)
            return
        if cmd.startswith("speed "):
            try:
                x = float(cmd.split()[1])
            except (IndexError, ValueError):
                return
            if self._pacer is not None and 0.01 <= x <= 100:
                self._pacer.period_ns = round(self.dt_ns / x)
                self._event("command", None, cmd)
            return
        armed = [i for i, s in enumerate(self.slots) if s.entry.armed_by == cmd]
        if cmd not in ("pause", "resume", "reset", "replay") and not armed:
            return
        self._event("command", None, cmd)
        if armed:
            for i in armed:
                self._switch(i, not self.slots[i].on, t_loop_ns)
        elif cmd == "pause":
            self._pause(t_loop_ns)
        elif cmd == "resume":
            self.paused = False
        elif cmd == "replay":
            self.last_push.replay(self.world)
        else:
            self._reset()

    def _reconfigure(self, cmd: str, text: str) -> None:
        """The world takes over the live tables of the config ``text`` (the others wait for
        a restart); a reset builds the world so, and impact mocks draw from its presets."""
        try:
            cfg = read_config_text(text, "the config command")
        except UserError as exc:
            self._event("error", None, f"config not applied: {exc}")
            return
        self._event("command", None, cmd)
        self.world.reconfigure(cfg)
        self.cfg = self.world.cfg
        for s in self.slots:
            if isinstance(s.dev, ImpactMock):
                s.dev.presets = self.cfg.impacts

    def _pause(self, t_loop_ns: int) -> None:
        """The world stops stepping; a frozen world pushes no hand."""
        self.paused = True
        if self.haptics is not None:
            zero = np.zeros((len(self.coupled), 3))
            self.haptics.command(zero)
            self._feedback(zero, np.zeros(len(zero), bool), self.tick, t_loop_ns * 1e-9,
                           t_loop_ns)

    def _reset(self) -> None:
        """A fresh world; the router's forces are no longer in it."""
        self.world = self._new_world()
        self.router.world_replaced()

    def _switch(self, i: int, on: bool, t_loop_ns: int) -> None:
        """Switch an armed device on (open it: a mock's script starts now) or off (close
        it, drop what it had queued, let go). A replayed device is only gated: it replays
        what the recorded one delivered while it was on."""
        slot = self.slots[i]
        slot.on = on
        if not on:
            self._release(i)
        dev = slot.dev
        if dev is None or slot.replayed:
            return
        try:
            if on:
                dev.open()
            else:
                dev.close()
                dev.queue.get_all()
        except DeviceError as exc:
            slot.on = False
            self._device_event(i, "error", str(exc), t_loop_ns)

    # -- status, snapshots, the end ------------------------------------------------------------
    def _device_status(self, elapsed_s: float) -> list[dict[str, Any]]:
        out = []
        for i, s in enumerate(self.slots):
            s.rate_hz = s.rate_count / elapsed_s if elapsed_s > 0 else 0.0
            s.rate_count = 0
            c = s.dev.counters.as_dict() if s.dev is not None else {}
            out.append({"index": i, "name": s.name, "connected": s.connected,
                        "rate_hz": round(s.rate_hz, 1), "samples": c.get("samples", 0),
                        "invalid": c.get("invalid", 0), "dropped": c.get("dropped", 0),
                        "disconnects": c.get("disconnects", 0),
                        "reconnects": c.get("reconnects", 0),
                        "not_recorded": s.not_recorded})
        return out

    def _status(self, now_ns: int, t_loop_ns: int) -> None:
        self.stats.update_rate(now_ns)
        window = max(1, round(self.stats.rate_window_s * 1e9 / self.stats.period_ns))
        summary = channels.loop.message(
            self.stats.summary(last=window), self._device_status(self.stats.rate_window_s),
            t_loop_ns * 1e-9, self.tick, self.world.time)
        if self.recorder is not None:
            self.recorder.write(LOOP, t_loop_ns, summary)
        if self.on_status is not None:
            self.on_status(summary)
        if self._last_status is None and self.on_advice is not None:
            line = advice(cost_of(self.stats), 1.0 / self.dt)
            if line:
                self.on_advice(line)
        self._last_status = summary

    def _publish(self, running: bool = True) -> None:
        a = self.applied
        lp = self.last_push
        d = len(self.slots)
        zeros_d = np.zeros((d, 3))
        status = self._last_status
        fresh = status is not None and status is not self._status_shown
        self._status_shown = status
        self.snapshot.publish(
            tick=self.tick, sim_time=self.world.time, state=self.world.state(copy=False),
            force=self.world.held_force, point=self.world.held_point,
            connected=np.array([s.connected for s in self.slots]),
            device_rate_hz=np.array([s.rate_hz for s in self.slots]),
            route_force=a.route_force if a is not None else zeros_d,
            route_point=a.route_point if a is not None else zeros_d,
            route_character=self.router.char if d else np.zeros(0, np.int64),
            route_active=a.route_active if a is not None else np.zeros(d, bool),
            loop_rate_hz=self.stats.rate_hz,
            lateness_p99_us=status["lateness_us"]["p99"] if status else 0.0,
            overruns=self.stats.overruns_1ms, paused=self.paused, running=running,
            status=status if fresh else None, devices=self._device_snapshot(),
            push=(lp.pushes, lp.replays, lp.replaying, lp.t0),
            target_rate_hz=1.0 / self.dt,
            contacts=self._snapshot_contacts(running))

    def _snapshot_contacts(self, running: bool) -> Contacts | None:
        """The contacts for this snapshot, or None (the last published stay): at most every
        ``CONTACTS_TICKS`` ticks, and with the last snapshot."""
        if running and self.tick < self._contacts_due:
            return None
        self._contacts_due = self.tick + CONTACTS_TICKS
        return self.world.contacts()

    def _device_snapshot(self) -> dict[str, np.ndarray]:
        """The per-device snapshot fields: switched off, and the proxies of handles."""
        d = len(self.slots)
        out: dict[str, np.ndarray] = {"device_off": np.array([not s.on for s in self.slots],
                                                             bool)}
        if self.haptics is None:
            return out
        from interact.loop_snapshot import COUPLED, NO_PROXY, RELEASED

        ids = self.coupled
        c = self.haptics.coupling
        state = np.full(d, NO_PROXY)
        state[ids] = np.where(c.active, COUPLED, RELEASED)
        proxy, radius, feedback = np.zeros((d, 3)), np.zeros(d), np.zeros((d, 3))
        proxy[ids] = c.proxy_state()[0]
        radius[ids] = [cc.proxy_radius for cc in self.couplings]
        feedback[ids] = self.feedback
        out.update(proxy_state=state, proxy=proxy, proxy_radius=radius, feedback=feedback)
        return out

    def _finish(self, wall_s: float, error: str | None) -> SessionResult:
        reason = self.stop_reason or "stopped"
        devs = self._device_status(max(wall_s, 1e-9))
        for d, c, s in zip(devs, self.router.counters, self.slots, strict=True):
            d["applied"] = c.applied if s.handle is None else int(self.coupled_ticks[s.handle])
            d["expired"] = c.expired
            d["nonfinite"] = c.nonfinite
            d["rejected"] = c.rejected
        loop = self.stats.summary() if self.stats.ticks else {"ticks": 0}
        loop.update(self.stats.work_summary())
        if self.snapshot is not None:
            self._publish(running=False)
        rec = self.recorder
        if rec is not None:
            self._event("stopped", None, reason, ticks=self.tick, steps=self.steps)
            rec.close({"ticks": str(self.tick), "steps": str(self.steps),
                       "sim_time": repr(self.world.time), "stop_reason": reason,
                       "loop": json.dumps(loop), "devices": json.dumps(devs)})
            error = error or rec.error
        return SessionResult(ticks=self.tick, steps=self.steps, sim_time=self.world.time,
                             wall_s=wall_s, stop_reason=reason, loop=loop, devices=devs,
                             record=str(rec.path) if rec else None,
                             record_messages=rec.messages if rec else 0, error=error)


def run_session(opts: SessionOptions, **kw: Any) -> SessionResult:
    """Build and run a session in this process."""
    return Session(opts, **kw).run()
