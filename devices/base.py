"""The device interface every driver implements, and the reader thread that runs it.

A driver subclasses :class:`Device` and fills in three hooks; the base class does the rest
(thread, bounded queue, calibration, tare, range checks, counters, reconnects, events):

``_connect()``
    Open the hardware and run its handshake; set ``self.info``. Raise a
    :class:`devices.errors.DeviceError` subclass with a one-line message if that fails.
``_read() -> list[Sample]``
    Called in a loop on the reader thread. Block at most ~50 ms, return the samples decoded
    (build them with :meth:`Device.force_samples` / :meth:`pose_samples` /
    :meth:`handle_samples`, which apply calibration and validity), raise
    :class:`devices.errors.Disconnected` when the port vanishes.
``_disconnect()``
    Close the hardware (idempotent).

Handles also implement ``_send_force(force_device_frame)``; :meth:`set_force` converts,
clamps and NaN-guards before calling it, and zero force is sent before a disconnect is
reported.
"""

from __future__ import annotations

import collections
import math
import threading
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

import numpy as np

from common.configfile import parse_bool
from common.numbers import parse_float
from devices.calibration import Calibration
from devices.clock import WALL_CLOCK, Clock
from devices.errors import DeviceError, DeviceOptionError, Disconnected
from devices.samples import ForceSample, HandleSample, PoseSample, Sample

KINDS = ("force", "pose", "handle")


@dataclass(frozen=True)
class Option:
    """One driver option, settable in the URL query or a device file's ``[options]``."""

    name: str
    type: type
    default: Any
    help: str
    choices: tuple[Any, ...] | None = None
    min: float | None = None
    max: float | None = None

    def convert(self, value: Any, where: str) -> Any:
        """Check and convert ``value`` (a query string or a TOML value); errors name ``where``."""
        try:
            if self.type is bool:
                value = parse_bool(value)
            elif self.type is int:
                if isinstance(value, bool) or (not isinstance(value, int | str)):
                    raise ValueError
                if isinstance(value, str) and "_" in value:  # int("1_0", 0) is 10
                    raise ValueError
                value = int(value, 0) if isinstance(value, str) else value
            elif self.type is float:
                if isinstance(value, bool):
                    raise ValueError
                value = parse_float(value) if isinstance(value, str) else float(value)
                if not math.isfinite(value):
                    raise DeviceOptionError(f"{where}: option {self.name}={value!r}: must be "
                                            "finite")
            else:
                value = str(value)
        except ValueError:
            raise DeviceOptionError(
                f"{where}: option {self.name}={value!r}: must be {self.type.__name__}") from None
        if self.choices is not None and value not in self.choices:
            raise DeviceOptionError(f"{where}: option {self.name}={value!r}: must be one of "
                                    + ", ".join(str(c) for c in self.choices))
        if self.min is not None and value < self.min:
            raise DeviceOptionError(f"{where}: option {self.name}={value!r}: must be >= {self.min}")
        if self.max is not None and value > self.max:
            raise DeviceOptionError(f"{where}: option {self.name}={value!r}: must be <= {self.max}")
        return value


@dataclass(frozen=True)
class UsbId:
    """A USB vendor and product id that a driver serves, and the model's name."""

    vid: int
    pid: int | None  # None: every product of this vendor
    name: str
    url: str | None = None  # the URL that opens it, where its port is not the driver's target


@dataclass
class DeviceSpec:
    """What the device can do, as CHAI3D's cHapticDeviceInfo: limits the loop must respect.

    Ranges are per-axis magnitudes in the device frame; a measured value beyond them makes
    the sample invalid. None = unknown / not applicable.
    """

    max_force: float | None = None  # N, magnitude a handle can render / a sensor can read
    force_range: tuple[float, float, float] | None = None  # N per axis
    torque_range: tuple[float, float, float] | None = None  # N·m per axis
    max_stiffness: float | None = None  # N/m a handle renders stably
    max_damping: float | None = None  # N·s/m
    workspace_radius: float | None = None  # m
    workspace_min: tuple[float, float, float] | None = None  # m, device frame
    workspace_max: tuple[float, float, float] | None = None

    def updated(self, values: dict[str, Any]) -> DeviceSpec:
        d = asdict(self)
        d.update(values)
        return DeviceSpec(**d)


@dataclass
class DeviceInfo:
    """Who the device is: driver scheme, port, serial number, nominal rate, spec."""

    driver: str
    kind: str
    url: str = ""
    port: str = ""
    serial: str | None = None
    model: str | None = None
    firmware: str | None = None
    rate_hz: float | None = None
    spec: DeviceSpec = field(default_factory=DeviceSpec)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class Counters:
    """What happened on the wire; cumulative over reconnects.

    frames: good frames decoded; checksum_errors: whole frames whose check failed;
    resyncs: runs of bytes skipped to find the next frame (garbage, truncation);
    invalid: decoded samples flagged invalid (status, NaN, out of range);
    lost: frames the device numbered but that never arrived (sequence gaps);
    dropped: samples lost because the queue was full; reconnects: successful reopens.
    """

    frames: int = 0
    checksum_errors: int = 0
    resyncs: int = 0
    invalid: int = 0
    lost: int = 0
    dropped: int = 0
    reconnects: int = 0
    disconnects: int = 0
    bytes: int = 0
    samples: int = 0
    first_ns: int | None = None
    last_ns: int | None = None

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("first_ns")
        d.pop("last_ns")
        d["rate_hz"] = self.rate_hz
        return d

    @property
    def rate_hz(self) -> float | None:
        """Mean sample arrival rate since the first sample."""
        if self.first_ns is None or self.last_ns is None or self.last_ns <= self.first_ns:
            return None
        return (self.samples - 1) * 1e9 / (self.last_ns - self.first_ns)


@dataclass(frozen=True)
class DeviceEvent:
    t_ns: int
    kind: str  # connected | disconnected | reconnected | error
    message: str = ""


class SampleQueue:
    """Bounded FIFO from the reader thread to the loop; the oldest samples are dropped (and
    counted) when the loop falls behind, so memory stays bounded."""

    def __init__(self, maxlen: int, counters: Counters) -> None:
        self.maxlen = maxlen
        self._dq: collections.deque[Sample] = collections.deque(maxlen=maxlen)
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._counters = counters

    def put_many(self, samples: Sequence[Sample]) -> None:
        if not samples:
            return
        with self._lock:
            over = len(self._dq) + len(samples) - self.maxlen
            if over > 0:
                self._counters.dropped += over
            self._dq.extend(samples)
        self._ready.set()

    def get_all(self) -> list[Sample]:
        if not self._dq:  # most ticks: nothing arrived, no lock to take (get re-checks)
            return []
        with self._lock:
            out = list(self._dq)
            self._dq.clear()
            self._ready.clear()
        return out

    def get(self, timeout: float | None) -> Sample | None:
        """The oldest sample, waiting up to ``timeout`` s (None = forever)."""
        while True:
            with self._lock:
                if self._dq:
                    return self._dq.popleft()
                self._ready.clear()
            if not self._ready.wait(timeout):
                return None
            timeout = None if timeout is None else 0.0  # got a signal; retry once

    def __len__(self) -> int:
        return len(self._dq)


class Device:
    """Base class of every device; see the module docstring for the driver hooks.

    Use as a context manager, or ``open()`` / ``close()``. Consume with :meth:`poll`
    (everything pending, never blocks), :meth:`read` (one sample, waits) or :meth:`samples`.
    """

    scheme: ClassVar[str] = ""
    kind: ClassVar[str] = "force"
    description: ClassVar[str] = ""
    OPTIONS: ClassVar[tuple[Option, ...]] = ()
    SPEC: ClassVar[DeviceSpec] = DeviceSpec()
    USB_IDS: ClassVar[tuple[UsbId, ...]] = ()  # what discovery and the udev rules know it by
    BUS: ClassVar[str] = ""  # "serial", "hid" or "usb": what discovery puts in its URL
    # how long the reader waits between attempts to reopen a vanished port
    RECONNECT_INTERVAL_S: ClassVar[float] = 0.2

    def __init__(
        self,
        target: str = "",
        *,
        options: dict[str, Any] | None = None,
        calibration: Calibration | None = None,
        clock: Clock | None = None,
        spec: dict[str, Any] | None = None,
        name: str | None = None,
        url: str | None = None,
        queue_size: int = 10_000,
        tare: str = "none",
        tare_samples: int = 100,
        reconnect: bool = True,
    ) -> None:
        self.target = target
        self.url = url or f"{self.scheme}://{target}"
        self.name = name or self.url
        self.options = resolve_options(type(self), options or {}, self.url)
        self.calibration = calibration or Calibration()
        self.clock = clock or WALL_CLOCK
        self.counters = Counters()
        self.info = DeviceInfo(driver=self.scheme, kind=self.kind, url=self.url, port=target,
                               spec=self.SPEC.updated(spec or {}))
        self.queue = SampleQueue(queue_size, self.counters)
        self.reconnect = reconnect
        self.connected = False
        if tare not in ("none", "start"):
            raise DeviceOptionError(f"{self.url}: tare={tare!r}: must be none or start")
        self._tare_at_start = tare == "start"
        self._tare_samples = tare_samples
        self._tare_rows: list[np.ndarray] | None = None
        self._tare_needed = 0
        self._tare_done = threading.Event()
        self._bias_ready = True
        self._events: collections.deque[DeviceEvent] = collections.deque(maxlen=1000)
        self._seq = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._is_open = False
        # set_force (the loop's thread) and making a lost handle safe (the reader's) take
        # turns: once the zero went out, no command from a loop that had not noticed follows
        self._force_lock = threading.Lock()
        self.opened_ns = 0  # clock time when open() began: t = 0 for printed samples

    # ----------------------------------------------------------------- driver hooks
    def _device_index(self, target: str) -> int:
        """The index in a URL like ``falcon://1`` (empty: the first device)."""
        text = target.strip("/") or "0"
        try:
            return int(text)
        except ValueError:
            raise DeviceOptionError(f"{self.url}: {text!r} is not a device index "
                                    f"({self.scheme}://0, {self.scheme}://1, ...)") from None

    def _connect(self) -> None:
        raise NotImplementedError

    def _read(self) -> list[Sample]:
        raise NotImplementedError

    def _disconnect(self) -> None:
        """Close the hardware; called on close and after a disconnect (idempotent)."""

    def _send_force(self, force: np.ndarray) -> None:
        raise DeviceError(f"{self.url}: this device takes no force command")

    def _uses_thread(self) -> bool:
        """Whether samples come from a reader thread (False: generated in :meth:`poll`)."""
        return True

    @property
    def threaded(self) -> bool:
        """Whether this device reads on its own thread (with its clock: a mock on a
        simulated clock generates its samples in :meth:`poll` instead)."""
        return self._uses_thread()

    def _pump(self) -> None:
        """Generate samples up to now on the caller's thread (devices without a thread)."""

    # ----------------------------------------------------------------- lifecycle
    def open(self) -> Device:
        """Connect (handshake included) and start reading; errors are raised here, as one line."""
        if self._is_open:
            return self
        self._stop.clear()
        self.opened_ns = self.clock.now_ns()
        self._connect()
        self.connected = True
        self._is_open = True
        self._event("connected", self.info.port)
        if self._tare_at_start:
            self._bias_ready = False
            self.request_tare(self._tare_samples)
        if self._uses_thread():
            self._thread = threading.Thread(target=self._reader, name=f"device {self.name}",
                                            daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop the reader, zero any force output, close the hardware. Safe to call twice."""
        if not self._is_open:
            return
        self._stop.set()
        if self.connected:
            self._make_safe()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._disconnect()
        self.connected = False
        self._is_open = False

    def __enter__(self) -> Device:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._is_open

    # ----------------------------------------------------------------- consuming
    def poll(self) -> list[Sample]:
        """All samples that arrived since the last call (oldest first); never blocks."""
        self._raise_reader_error()
        self._pump()
        return self.queue.get_all()

    def read(self, timeout: float | None = 1.0) -> Sample | None:
        """The next sample, waiting up to ``timeout`` seconds; None on timeout."""
        self._raise_reader_error()
        self._pump()
        s = self.queue.get(0.0 if self.clock.simulated else timeout)
        self._raise_reader_error()
        return s

    def samples(self, count: int | None = None, timeout: float | None = 1.0) -> Iterator[Sample]:
        """Iterate over samples until ``count`` were read or none came for ``timeout`` s."""
        n = 0
        while count is None or n < count:
            s = self.read(timeout)
            if s is None:
                return
            n += 1
            yield s

    def poll_events(self) -> list[DeviceEvent]:
        """Connection events (connected, disconnected, reconnected, error) since last call."""
        out = []
        while self._events:
            out.append(self._events.popleft())
        return out

    # ----------------------------------------------------------------- commands
    def request_tare(self, n_samples: int | None = None) -> None:
        """Average the next ``n_samples`` valid samples and use the mean as the bias."""
        self._tare_done.clear()
        self._tare_rows = []
        self._tare_needed = n_samples or self._tare_samples

    def tare(self, n_samples: int | None = None, timeout: float = 5.0) -> np.ndarray:
        """Tare now and wait for it (wall clock only; on a simulated clock use
        :meth:`request_tare` and keep polling). Returns the new bias."""
        if self.clock.simulated:
            raise DeviceError(f"{self.url}: tare() waits on the wall clock; "
                              "use request_tare() and poll on a simulated clock")
        self.request_tare(n_samples)
        if not self._tare_done.wait(timeout):
            raise DeviceError(f"{self.url}: tare: no {self._tare_needed} valid samples "
                              f"within {timeout:g} s")
        return self.calibration.bias.copy()

    def set_force(self, force: Sequence[float]) -> np.ndarray:
        """Command a force (N, in the mount's target frame) to a handle.

        Non-finite components become zero; the magnitude is clamped to ``spec.max_force``.
        Returns the force sent, in the device frame; nothing is sent (zero returned) while
        the device is not connected.
        """
        f = np.asarray(force, float).reshape(3)
        if not np.all(np.isfinite(f)):
            f = np.zeros(3)
        f = self.calibration.to_device_force(f)
        limit = self.info.spec.max_force
        norm = float(np.linalg.norm(f))
        if limit is not None and norm > limit:
            f = f * (limit / norm)
        with self._force_lock:
            if not self.connected:
                return np.zeros(3)
            self._send_force(f)
        return f

    # ----------------------------------------------------------------- sample builders
    def force_samples(
        self,
        raw: np.ndarray,
        t_arrival_ns: int,
        *,
        valid: np.ndarray | None = None,
        reasons: Sequence[str | None] | None = None,
        t_device: Sequence[float | None] | np.ndarray | None = None,
        extras: Sequence[dict[str, Any]] | None = None,
    ) -> list[ForceSample]:
        """Force samples from (N, 6) raw wrenches in SI, all arrived at ``t_arrival_ns``.

        Applies scale/offset, flags non-finite or out-of-range values (and ``valid`` False
        rows, with ``reasons``) invalid, feeds a pending tare, removes bias and mounts.
        """
        raw = np.asarray(raw, float).reshape(-1, 6)
        n = raw.shape[0]
        if n == 0:
            return []
        measured = self.calibration.measured(raw)
        ok, why = self._validity(measured, valid, reasons, self.info.spec.force_range,
                                 self.info.spec.torque_range)
        n_taring = self._tare_gate(measured, ok)
        forces, torques = self.calibration.mount_wrench(measured)
        out = []
        for i in range(n):
            s = ForceSample(t_arrival_ns=t_arrival_ns, seq=self._next_seq(),
                            t_device=None if t_device is None else _opt_float(t_device[i]),
                            extras=dict(extras[i]) if extras is not None else {},
                            force=forces[i].copy(), torque=torques[i].copy())
            self._finish(s, ok[i], why[i], measured[i], i < n_taring)
            out.append(s)
        return out

    def pose_samples(
        self,
        position: np.ndarray,
        t_arrival_ns: int,
        *,
        orientation: np.ndarray | None = None,
        buttons: Sequence[int] | None = None,
        valid: np.ndarray | None = None,
        reasons: Sequence[str | None] | None = None,
        t_device: Sequence[float | None] | np.ndarray | None = None,
        extras: Sequence[dict[str, Any]] | None = None,
        velocity: np.ndarray | None = None,
        angular_velocity: np.ndarray | None = None,
        force_command: np.ndarray | None = None,
    ) -> list[PoseSample]:
        """Pose samples (or handle samples when this device is a handle) from (N, 3)
        positions in m in the device frame, optional (N, 4) orientations (w, x, y, z)."""
        pos = np.asarray(position, float).reshape(-1, 3)
        n = pos.shape[0]
        if n == 0:
            return []
        measured6 = np.zeros((n, 6))
        measured6[:, :3] = pos * self.calibration.scale[:3] + self.calibration.offset[:3]
        quat = (np.tile([1.0, 0, 0, 0], (n, 1)) if orientation is None
                else np.asarray(orientation, float).reshape(-1, 4))
        checks = [measured6, quat]
        if velocity is not None:
            checks.append(np.asarray(velocity, float).reshape(-1, 3))
        finite = np.all(np.isfinite(np.concatenate(checks, axis=1)), axis=1)
        ok, why = self._validity(measured6, valid, reasons, None, None)
        why = [w if f else (w or "not finite") for w, f in zip(why, finite, strict=True)]
        ok = ok & finite
        n_taring = self._tare_gate(measured6, ok)
        mounted = self.calibration.mount_position(measured6[:, :3])
        quat_m = self.calibration.mount_orientation(quat)
        is_handle = self.kind == "handle"
        if is_handle:
            vel = (np.zeros((n, 3)) if velocity is None
                   else self.calibration.mount_direction(np.asarray(velocity, float)))
            avel = (np.zeros((n, 3)) if angular_velocity is None
                    else np.asarray(angular_velocity, float) @ self.calibration.rotation.T)
            fcmd = (np.zeros((n, 3)) if force_command is None
                    else np.asarray(force_command, float).reshape(-1, 3)
                    @ self.calibration.rotation.T)
        out: list[PoseSample] = []
        for i in range(n):
            common = dict(t_arrival_ns=t_arrival_ns, seq=self._next_seq(),
                          t_device=None if t_device is None else _opt_float(t_device[i]),
                          extras=dict(extras[i]) if extras is not None else {},
                          position=mounted[i].copy(), orientation=quat_m[i].copy(),
                          buttons=int(buttons[i]) if buttons is not None else 0)
            if is_handle:
                s: PoseSample = HandleSample(velocity=vel[i].copy(),
                                             angular_velocity=avel[i].copy(),
                                             force_command=fcmd[i].copy(), **common)
            else:
                s = PoseSample(**common)
            self._finish(s, ok[i], why[i], measured6[i], i < n_taring)
            out.append(s)
        return out

    handle_samples = pose_samples

    # ----------------------------------------------------------------- internals
    def _validity(self, measured: np.ndarray, valid: np.ndarray | None,
                  reasons: Sequence[str | None] | None,
                  force_range: Sequence[float] | None,
                  torque_range: Sequence[float] | None) -> tuple[np.ndarray, list[str | None]]:
        n = measured.shape[0]
        ok = np.ones(n, bool) if valid is None else np.asarray(valid, bool).copy()
        why: list[str | None] = list(reasons) if reasons is not None else [None] * n
        for i in np.flatnonzero(~ok):
            why[i] = why[i] or "flagged by device"
        finite = np.all(np.isfinite(measured), axis=1)
        limits = None
        if force_range is not None or torque_range is not None:
            limits = np.concatenate([np.asarray(force_range if force_range is not None
                                                else (np.inf,) * 3, float),
                                     np.asarray(torque_range if torque_range is not None
                                                else (np.inf,) * 3, float)])
        with np.errstate(invalid="ignore"):
            inrange = (np.ones(n, bool) if limits is None
                       else np.all(np.abs(measured) <= limits, axis=1))
        for i in np.flatnonzero(ok & ~(finite & inrange)):
            why[i] = "not finite" if not finite[i] else "beyond sensor range"
        ok &= finite & inrange
        return ok, why

    def _tare_gate(self, measured: np.ndarray, ok: np.ndarray) -> int:
        """Rows at the start of this batch to flag 'taring' (only while no bias exists)."""
        ready_before = self._bias_ready
        n = self._feed_tare(measured, ok)
        if self._tare_rows is None:
            self._bias_ready = True
        return 0 if ready_before else n

    def _feed_tare(self, measured: np.ndarray, ok: np.ndarray) -> int:
        """Feed a pending tare; returns how many leading rows of this batch came before the
        bias was ready (all rows if the tare is still going, 0 if none is pending)."""
        if self._tare_rows is None:
            return 0
        idx = np.flatnonzero(ok)
        have = sum(r.shape[0] for r in self._tare_rows)
        need = self._tare_needed - have
        if idx.size < need:
            self._tare_rows.append(measured[idx])
            return measured.shape[0]
        self._tare_rows.append(measured[idx[:need]])
        bias = np.zeros(6)
        bias[:] = np.concatenate(self._tare_rows).mean(axis=0)
        self.calibration.bias = bias
        self._tare_rows = None
        self._tare_done.set()
        return int(idx[need - 1]) + 1

    def _finish(self, s: Sample, ok: bool, why: str | None, measured: np.ndarray,
                taring: bool) -> None:
        if not ok:
            s.invalidate(why or "invalid")
            s.extras["raw"] = {"measured": measured.copy()}
            self.counters.invalid += 1
        elif taring:
            s.invalidate("taring")

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    def _deliver(self, samples: list[Sample]) -> None:
        if not samples:
            return
        c = self.counters
        c.samples += len(samples)
        if c.first_ns is None:
            c.first_ns = samples[0].t_arrival_ns
        c.last_ns = samples[-1].t_arrival_ns
        self.queue.put_many(samples)

    def _event(self, kind: str, message: str = "") -> None:
        self._events.append(DeviceEvent(self.clock.now_ns(), kind, message))

    def _zero_output(self) -> None:
        try:
            self._send_force(np.zeros(3))
        except Exception:  # noqa: BLE001 - the port is going away; best effort only
            pass

    def _make_safe(self) -> None:
        """Stop taking force commands and zero a handle's output, as one step."""
        with self._force_lock:
            self.connected = False
            if self.kind == "handle":
                self._zero_output()

    def _raise_reader_error(self) -> None:
        if self._error is not None:
            err, self._error = self._error, None
            if isinstance(err, DeviceError):
                raise err
            raise DeviceError(f"{self.url}: reader failed: {type(err).__name__}: {err}") from err

    def _lost(self, why: str) -> None:
        """The port vanished: make outputs safe, then report it."""
        self._make_safe()
        self.counters.disconnects += 1
        self._event("disconnected", why)
        self._disconnect()

    def _reconnect_until_stopped(self) -> bool:
        while not self._stop.wait(self.RECONNECT_INTERVAL_S):
            try:
                self._connect()
            except (DeviceError, Disconnected, OSError):
                self._disconnect()
                continue
            self.connected = True
            self.counters.reconnects += 1
            self._event("reconnected", self.info.port)
            return True
        return False

    def _reader(self) -> None:
        while not self._stop.is_set():
            try:
                self._deliver(self._read())
            except Disconnected as exc:
                if self._stop.is_set():
                    return
                self._lost(str(exc) or "port vanished")
                if not self.reconnect or not self._reconnect_until_stopped():
                    return
            except BaseException as exc:  # noqa: BLE001 - handed to the caller by poll()
                self._error = exc
                self._event("error", f"{type(exc).__name__}: {exc}")
                return


def _opt_float(v: Any) -> float | None:
    return None if v is None else float(v)


COMMON_OPTIONS: tuple[Option, ...] = (
    Option("queue", int, 10_000, "samples held for the loop before the oldest are dropped",
           min=1),
    Option("tare", str, "none", "tare (bias) at start: none or start", choices=("none", "start")),
    Option("tare_samples", int, 100, "samples averaged by a tare", min=1),
    Option("reconnect", bool, True, "reopen the port when it comes back after a disconnect"),
)


def resolve_options(cls: type[Device], given: dict[str, Any], where: str) -> dict[str, Any]:
    """Defaults of ``cls.OPTIONS`` updated with ``given`` (converted and checked)."""
    spec = {o.name: o for o in cls.OPTIONS}
    out = {o.name: o.default for o in cls.OPTIONS}
    for key, value in given.items():
        if key not in spec:
            known = ", ".join(sorted(spec) + [o.name for o in COMMON_OPTIONS] + ["scale", "offset",
                                                                            "config"])
            raise DeviceOptionError(f"{where}: unknown option {key!r} (known: {known})")
        out[key] = spec[key].convert(value, where)
    return out
