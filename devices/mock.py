"""Mock devices: scripted or random forces and a scripted handle, on a simulated or wall clock.

``mock://KIND?options``; KIND is ``impacts``, ``random-impacts``, ``constant``, ``sine`` or
``handle``. Every mock emits ``rate`` samples per second at times ``t0 + k / rate`` (t0 = when
it was opened). On a :class:`devices.SimClock` it has no thread: each :meth:`poll` generates
the samples due up to the clock's time, so the same clock steps give the same samples. On the
wall clock a reader thread emits them as time passes. Random mocks draw from
``numpy.random.default_rng(seed)``: the same seed gives the same samples.

Impacts carry where they act as data, for the session to map onto a character: while an
impact is on, the sample's force is its vector in the character's heading frame S_c (x left,
y up, z forward) and ``extras`` holds ``impact`` (index), ``h`` (m above the floor),
``pos_deg``, ``dir_deg``, ``magnitude`` (N), ``duration`` (s) and, where it came from a preset,
``strength`` ("weak"/"strong"). Geometry (paper Figure 9, seen from above, angles counter-
clockwise about +y, 0 = straight ahead): the point is on the body at azimuth ``pos_deg`` from
the front, at height ``h``; the force is horizontal and pushes into the body along azimuth
``pos_deg + dir_deg``: ``F = -|F| (sin(pos+dir), 0, cos(pos+dir))``. So pos = dir = 0 pushes
the chest straight backwards.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from common.configfile import load_toml
from common.impacts import NAMES as PRESET_NAMES
from common.impacts import ImpactPresets, read_impact_presets
from common.numbers import parse_float
from devices.base import Device, DeviceSpec, Option
from devices.errors import DeviceOptionError
from devices.samples import Sample

FIG9_POS_DEG = (-45.0, 0.0, 45.0)
FIG9_DIR_DEG = (-45.0, 0.0, 45.0)
FIG9_H = (0.0, 0.5, 1.0)
FIG9_STRENGTHS = PRESET_NAMES
# The paper's 54 conditions: (pos_deg, dir_deg, h, strength)
FIGURE9_CONDITIONS: tuple[tuple[float, float, float, str], ...] = tuple(
    itertools.product(FIG9_POS_DEG, FIG9_DIR_DEG, FIG9_H, FIG9_STRENGTHS))


def impact_force(magnitude: float, pos_deg: float, dir_deg: float) -> np.ndarray:
    """The Figure 9 force vector in the heading frame (see the module docstring)."""
    a = math.radians(pos_deg + dir_deg)
    return -magnitude * np.array([math.sin(a), 0.0, math.cos(a)])


@dataclass(frozen=True)
class Impact:
    """One scripted impact: on from ``t`` for ``duration`` s."""

    t: float
    force: tuple[float, float, float]
    duration: float
    h: float
    pos_deg: float
    dir_deg: float
    magnitude: float
    strength: str | None = None

    def extras(self, index: int) -> dict[str, Any]:
        d: dict[str, Any] = {"impact": index, "h": self.h, "pos_deg": self.pos_deg,
                             "dir_deg": self.dir_deg, "magnitude": self.magnitude,
                             "duration": self.duration}
        if self.strength is not None:
            d["strength"] = self.strength
        return d


def _vector(text: str, n: int, where: str, key: str) -> np.ndarray:
    try:
        vals = [parse_float(v) for v in str(text).split(",")]
    except ValueError:
        vals = []
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise DeviceOptionError(f"{where}: option {key}={text!r}: must be {n} comma-separated "
                                "finite numbers")
    return np.array(vals)


class MockDevice(Device):
    """``mock://KIND``: dispatches to the mock class for KIND."""

    scheme = "mock"
    description = "mock devices: impacts, random-impacts, constant, sine, handle"

    @classmethod
    def for_target(cls, target: str) -> type[Device]:
        kind = target.strip("/")
        try:
            return MOCKS[kind]
        except KeyError:
            raise DeviceOptionError(f"mock://{target}: unknown mock {kind!r} "
                                    f"(known: {', '.join(MOCKS)})") from None


class _Generated(Device):
    """A device whose samples are a function of time on a fixed grid of ``rate`` Hz."""

    scheme = "mock"
    RATE_OPTION = Option("rate", float, 1000.0, "samples per second", min=1.0, max=100_000.0)
    MAX_PER_POLL: ClassVar[int] = 1_000_000  # a clock jumped far ahead: bound the work

    def _connect(self) -> None:
        self._rate = float(self.options["rate"])
        self._t0_ns = self.clock.now_ns()
        self._k = 0  # next sample index
        self.info.rate_hz = self._rate
        self.info.port = self.target
        self.info.model = f"mock {self.target}"

    def _uses_thread(self) -> bool:
        return not self.clock.simulated

    def _due(self, now_ns: int) -> np.ndarray:
        """Indices of the samples whose time has come."""
        last = math.floor((now_ns - self._t0_ns) * self._rate / 1e9)
        k1 = min(last + 1, self._k + self.MAX_PER_POLL)
        ks = np.arange(self._k, max(self._k, k1))
        self._k = max(self._k, k1)
        return ks

    def _generate(self, now_ns: int) -> list[Sample]:
        ks = self._due(now_ns)
        if ks.size == 0:
            return []
        t = ks / self._rate
        out: list[Sample] = []
        # one sample per index, stamped with its own grid time (deterministic)
        for k, s in zip(ks.tolist(), self._samples(t, ks), strict=True):
            s.t_arrival_ns = self._t0_ns + round(k * 1e9 / self._rate)
            s.t_device = k / self._rate
            out.append(s)
        self.counters.frames += len(out)
        return out

    def _pump(self) -> None:
        if self.clock.simulated and self.is_open:
            self._deliver(self._generate(self.clock.now_ns()))

    def _read(self) -> list[Sample]:
        next_ns = self._t0_ns + math.ceil(self._k * 1e9 / self._rate)
        wait = (next_ns - self.clock.now_ns()) / 1e9
        if wait > 0 and self._stop.wait(min(wait, 0.05)):
            return []
        return self._generate(self.clock.now_ns())

    def _samples(self, t: np.ndarray, ks: np.ndarray) -> list[Sample]:
        raise NotImplementedError


class _ForceMock(_Generated):
    kind = "force"
    SPEC = DeviceSpec(force_range=(5000.0,) * 3, torque_range=(1000.0,) * 3)

    def _wrench(self, t: np.ndarray) -> tuple[np.ndarray, list[dict[str, Any]] | None]:
        raise NotImplementedError

    def _samples(self, t: np.ndarray, ks: np.ndarray) -> list[Sample]:
        w, extras = self._wrench(t)
        return list(self.force_samples(w, 0, extras=extras))


class ConstantMock(_ForceMock):
    """A constant wrench, optionally with seeded Gaussian noise."""

    description = "constant force/torque (+ optional noise)"
    OPTIONS = (
        _Generated.RATE_OPTION,
        Option("force", str, "0,0,0", "force fx,fy,fz (N)"),
        Option("torque", str, "0,0,0", "torque tx,ty,tz (N·m)"),
        Option("noise", float, 0.0, "std of Gaussian noise on every channel", min=0.0),
        Option("seed", int, 0, "noise seed"),
    )

    def _connect(self) -> None:
        super()._connect()
        o = self.options
        self._w = np.concatenate([_vector(o["force"], 3, self.url, "force"),
                                  _vector(o["torque"], 3, self.url, "torque")])
        self._rng = np.random.default_rng(o["seed"])

    def _wrench(self, t: np.ndarray) -> tuple[np.ndarray, None]:
        w = np.tile(self._w, (t.size, 1))
        if self.options["noise"]:
            w += self._rng.normal(0.0, self.options["noise"], w.shape)
        return w, None


class SineMock(ConstantMock):
    """``offset + amplitude * sin(2π f t + phase)`` per channel (force, then torque)."""

    description = "sinusoidal force/torque"
    OPTIONS = (
        _Generated.RATE_OPTION,
        Option("amplitude", str, "0,0,10", "force amplitude ax,ay,az (N)"),
        Option("torque_amplitude", str, "0,0,0", "torque amplitude (N·m)"),
        Option("force", str, "0,0,0", "force offset (N)"),
        Option("torque", str, "0,0,0", "torque offset (N·m)"),
        Option("freq", float, 1.0, "frequency (Hz)", min=0.0),
        Option("phase_deg", float, 0.0, "phase (deg)"),
        Option("noise", float, 0.0, "std of Gaussian noise on every channel", min=0.0),
        Option("seed", int, 0, "noise seed"),
    )

    def _connect(self) -> None:
        super()._connect()
        o = self.options
        self._amp = np.concatenate([_vector(o["amplitude"], 3, self.url, "amplitude"),
                                    _vector(o["torque_amplitude"], 3, self.url,
                                            "torque_amplitude")])

    def _wrench(self, t: np.ndarray) -> tuple[np.ndarray, None]:
        w, _ = super()._wrench(t)
        s = np.sin(2 * math.pi * self.options["freq"] * t + math.radians(self.options["phase_deg"]))
        return w + s[:, None] * self._amp, None


class ImpactMock(_ForceMock):
    """Base of the impact mocks: a time-sorted list of :class:`Impact`; zero between them.

    ``weak`` and ``strong`` mean the session's presets: the session sets :attr:`presets`
    from its config's ``[impacts]`` before opening; alone, the shipped paper.toml's apply.
    """

    presets: ImpactPresets | None = None

    SHAPE = Option("shape", str, "square", "pulse shape: square or halfsine",
                   choices=("square", "halfsine"))

    def _connect(self) -> None:
        super()._connect()
        if self.presets is None:
            self.presets = read_impact_presets()
        self.impacts: list[Impact] = []
        self._next_impact = 0

    def impact(self, index: int) -> Impact:
        """The ``index``-th impact (drawn lazily for endless random scripts)."""
        while len(self.impacts) <= index:
            nxt = self._make_impact(len(self.impacts))
            if nxt is None:
                raise IndexError(index)
            self.impacts.append(nxt)
        return self.impacts[index]

    def _make_impact(self, index: int) -> Impact | None:
        raise NotImplementedError

    def _wrench(self, t: np.ndarray) -> tuple[np.ndarray, list[dict[str, Any]]]:
        w = np.zeros((t.size, 6))
        extras: list[dict[str, Any]] = [{} for _ in range(t.size)]
        halfsine = self.options["shape"] == "halfsine"
        j = self._next_impact
        # advance past impacts that ended before this batch
        while True:
            try:
                imp = self.impact(j)
            except IndexError:
                break
            if imp.t + imp.duration <= t[0]:
                j += 1
                continue
            if imp.t > t[-1]:
                break
            on = (t >= imp.t) & (t < imp.t + imp.duration)
            idx = np.flatnonzero(on)
            prof = (np.sin(math.pi * (t[idx] - imp.t) / imp.duration) if halfsine
                    else np.ones(idx.size))
            w[idx, :3] = prof[:, None] * np.asarray(imp.force)
            ext = imp.extras(j)
            for i in idx.tolist():
                extras[i] = dict(ext)
            if imp.t + imp.duration > t[-1]:
                break
            j += 1
        self._next_impact = j
        return w, extras

    def _preset_magnitude(self, value: str) -> tuple[float, str | None]:
        if value in PRESET_NAMES:
            return self.presets.magnitude(value), value
        try:
            m = float(value)
        except ValueError:
            m = -1.0
        if not (math.isfinite(m) and m >= 0):
            raise DeviceOptionError(f"{self.url}: option magnitude={value!r}: must be weak, "
                                    "strong or a force in N")
        return m, None


class ImpactsMock(ImpactMock):
    """Scripted impacts: one family from the URL (``t``, ``repeat``, ``count``) or a list
    from a TOML file (``file=``: ``[[impact]] t, magnitude|force, pos_deg, dir_deg, h,
    duration``)."""

    description = "scripted impacts (time, force, duration, body point)"
    OPTIONS = (
        _Generated.RATE_OPTION,
        ImpactMock.SHAPE,
        Option("t", float, 1.0, "time of the first impact (s after open)", min=0.0),
        Option("magnitude", str, "strong", "weak, strong (configs/paper.toml) or N"),
        Option("force", str, "", "explicit force fx,fy,fz (N, heading frame) instead of "
                                 "magnitude/direction"),
        Option("pos_deg", float, 0.0, "azimuth of the point on the body (deg)"),
        Option("dir_deg", float, 0.0, "direction of the push relative to the point (deg)"),
        Option("h", float, 1.0, "height of the point above the floor (m)", min=0.0),
        Option("duration", float, 0.0, "pulse length (s); 0 = [impacts] duration",
               min=0.0),
        Option("repeat", float, 0.0, "period between impacts (s); 0 = once", min=0.0),
        Option("count", int, 1, "number of impacts (with repeat); 0 = endless", min=0),
        Option("file", str, "", "TOML file with [[impact]] tables"),
    )

    def _connect(self) -> None:
        super()._connect()
        o = self.options
        self._file_impacts = self._load_file(o["file"]) if o["file"] else None

    def _load_file(self, path: str) -> list[Impact]:
        root = load_toml(path)
        out = []
        for sec in root.tables("impact"):
            mag_v = sec.data.get("magnitude", "strong")
            mag, strength = self._preset_magnitude(str(mag_v))
            sec._read.add("magnitude")
            pos, dirn = sec.float("pos_deg", 0.0), sec.float("dir_deg", 0.0)
            force = (sec.vector("force", 3) if sec.has("force")
                     else tuple(impact_force(mag, pos, dirn)))
            if sec.has("force"):
                mag, strength = float(np.linalg.norm(force)), None
            out.append(Impact(t=sec.float("t", min=0.0), force=tuple(force),
                              duration=sec.float("duration", self.presets.duration,
                                                 min=0.0, min_exclusive=True),
                              h=sec.float("h", 1.0, min=0.0), pos_deg=pos, dir_deg=dirn,
                              magnitude=mag, strength=strength))
            sec.check_unknown()
        root.check_unknown()
        return sorted(out, key=lambda i: i.t)

    def _make_impact(self, index: int) -> Impact | None:
        if self._file_impacts is not None:
            return self._file_impacts[index] if index < len(self._file_impacts) else None
        o = self.options
        count = o["count"] if o["repeat"] > 0 else 1
        if count and index >= count:
            return None
        mag, strength = self._preset_magnitude(o["magnitude"])
        if o["force"]:
            force = _vector(o["force"], 3, self.url, "force")
            mag, strength = float(np.linalg.norm(force)), None
        else:
            force = impact_force(mag, o["pos_deg"], o["dir_deg"])
        return Impact(t=o["t"] + index * o["repeat"], force=tuple(force.tolist()),
                      duration=o["duration"] or self.presets.duration, h=o["h"],
                      pos_deg=o["pos_deg"], dir_deg=o["dir_deg"], magnitude=mag,
                      strength=strength)


class RandomImpactsMock(ImpactMock):
    """The paper's experiment (§6.2, Figure 9): impacts drawn from the 54 conditions
    θpos, θdir ∈ {−45°, 0°, 45°}, h ∈ {0, 0.5, 1} m, weak/strong. ``draw=shuffle`` (default)
    uses every condition once per 54 impacts, in random order; ``uniform`` draws each
    impact independently."""

    description = "random impacts from the paper's 54 Figure 9 conditions"
    OPTIONS = (
        _Generated.RATE_OPTION,
        ImpactMock.SHAPE,
        Option("seed", int, 0, "random seed"),
        Option("start", float, 1.0, "time of the first impact (s after open)", min=0.0),
        Option("interval", float, 3.0, "time between impacts (s)", min=0.0,
               ),
        Option("count", int, 0, "number of impacts; 0 = endless", min=0),
        Option("draw", str, "shuffle", "shuffle (each condition once per 54) or uniform",
               choices=("shuffle", "uniform")),
        Option("duration", float, 0.0, "pulse length (s); 0 = [impacts] duration", min=0.0),
    )

    def _connect(self) -> None:
        super()._connect()
        if self.options["interval"] <= 0:
            raise DeviceOptionError(f"{self.url}: option interval must be > 0")
        self._rng = np.random.default_rng(self.options["seed"])
        self._order: list[int] = []

    def condition_index(self, index: int) -> int:
        if self.options["draw"] == "uniform":
            return int(self._rng.integers(len(FIGURE9_CONDITIONS)))
        if not self._order:
            self._order = self._rng.permutation(len(FIGURE9_CONDITIONS)).tolist()
        return self._order.pop(0)

    def _make_impact(self, index: int) -> Impact | None:
        o = self.options
        if o["count"] and index >= o["count"]:
            return None
        pos, dirn, h, strength = FIGURE9_CONDITIONS[self.condition_index(index)]
        mag = self.presets.magnitude(strength)
        return Impact(t=o["start"] + index * o["interval"],
                      force=tuple(impact_force(mag, pos, dirn).tolist()),
                      duration=o["duration"] or self.presets.duration, h=h, pos_deg=pos,
                      dir_deg=dirn, magnitude=mag, strength=strength)


class HandleMock(_Generated):
    """A haptic handle following a scripted trajectory, taking force commands.

    ``trajectory=circle`` (radius, freq, in the x-y plane of the device), ``line`` (along
    ``axis`` with amplitude ``radius``) or ``still``; ``center`` offsets it. Button 0 is
    pressed between ``press_start`` and ``press_end``. The last force command is echoed in
    each sample's ``force_command`` and kept in :attr:`last_force`.
    """

    kind = "handle"
    description = "scripted haptic handle (trajectory, buttons, force commands)"
    SPEC = DeviceSpec(max_force=10.0, max_stiffness=2000.0, max_damping=20.0,
                      workspace_radius=0.08, workspace_min=(-0.08, -0.08, -0.08),
                      workspace_max=(0.08, 0.08, 0.08))
    OPTIONS = (
        _Generated.RATE_OPTION,
        Option("trajectory", str, "circle", "circle, line or still",
               choices=("circle", "line", "still")),
        Option("radius", float, 0.03, "circle radius / line amplitude (m)", min=0.0),
        Option("freq", float, 0.5, "cycles per second", min=0.0),
        Option("axis", str, "x", "line axis", choices=("x", "y", "z")),
        Option("center", str, "0,0,0", "centre of the motion (m)"),
        Option("press_start", float, -1.0, "button 0 pressed from (s; <0 never)"),
        Option("press_end", float, -1.0, "button 0 released at (s)"),
    )

    def _connect(self) -> None:
        super()._connect()
        self._center = _vector(self.options["center"], 3, self.url, "center")
        self.last_force = np.zeros(3)
        self.info.serial = "MOCK-HANDLE"

    def _send_force(self, force: np.ndarray) -> None:
        self.last_force = np.asarray(force, float).copy()

    def trajectory(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities (N, 3) at times ``t``."""
        o = self.options
        w = 2 * math.pi * o["freq"]
        r = o["radius"]
        pos = np.tile(self._center, (t.size, 1))
        vel = np.zeros((t.size, 3))
        if o["trajectory"] == "circle":
            pos[:, 0] += r * np.cos(w * t)
            pos[:, 1] += r * np.sin(w * t)
            vel[:, 0] = -r * w * np.sin(w * t)
            vel[:, 1] = r * w * np.cos(w * t)
        elif o["trajectory"] == "line":
            a = "xyz".index(o["axis"])
            pos[:, a] += r * np.sin(w * t)
            vel[:, a] = r * w * np.cos(w * t)
        return pos, vel

    def _samples(self, t: np.ndarray, ks: np.ndarray) -> list[Sample]:
        pos, vel = self.trajectory(t)
        o = self.options
        pressed = (t >= o["press_start"]) & (t < o["press_end"]) if o["press_start"] >= 0 \
            else np.zeros(t.size, bool)
        return list(self.handle_samples(pos, 0, velocity=vel, buttons=pressed.astype(int),
                                        force_command=np.tile(self.last_force, (t.size, 1))))


MOCKS: dict[str, type[Device]] = {
    "impacts": ImpactsMock,
    "random-impacts": RandomImpactsMock,
    "constant": ConstantMock,
    "sine": SineMock,
    "handle": HandleMock,
}
