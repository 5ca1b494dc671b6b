"""The router: which device sample becomes which force, on which character, at which point.

Every device of a session has a :class:`Route` (from its ``--device URL#...`` fragment or a
``[[device]]`` table of the session config). Each loop tick the router takes, per device,
every *valid* sample that arrived (invalid ones are counted, never applied); each acts from
its arrival until the next valid one (sample-and-hold, for at most ``hold_s``), so that a
route is a force signal whose impulse (force x time) the router integrates into the world's
steps: a step gets the impulse of the signal up to its end, as a world-frame force (impulse
/ dt) at a world point on the character's body. Dropped or late ticks lose nothing: the
next step gets their impulse (:class:`Router`). The per-character totals go to
:meth:`sim.world.World.set_external_force` (plus the residual couple, when several pushes
act on one character, to :meth:`~sim.world.World.set_external_torque`).

What a force sample may say about itself, in ``extras`` (the contract for ``mouse://`` and
any other device that knows where it pushes; see interact/README.md):

``character``   int, the character pushed (default: the route's)
``point_body``  [x, y, z] in S_r (m): a body point (moves with the body)
``point_world`` [x, y, z] in the world (m): the body point that is there when the sample is
                applied; it then moves with the body
``h``, ``pos_deg``  a body-surface point as for an impact (m above the soles, azimuth)
``frame``       "world" | "body" (S_r) | "heading" (S_c): the frame of the force vector

A mock impact (``extras`` with ``impact``, ``h``, ``pos_deg``, ``dir_deg``, ``magnitude``, see
devices/mock.py) is mapped through :func:`sim.impacts.impact_geometry`: the sim's point and
direction, the sample's magnitude (so a half-sine pulse keeps its profile), the heading frame
frozen when the impact starts, exactly as ``World.schedule_impact`` does.

Non-finite values never reach the world: devices flag them invalid, and the router drops any
route whose computed force or point is not finite (counted in ``nonfinite``).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from common.configfile import parse_bool
from common.errors import ConfigError
from sim import kernels
from sim.config import CharacterConfig
from sim.controller import Kinematics
from sim.impacts import Impact, impact_geometry, surface_point
from sim.state import CharacterState, heading_angle, heading_frame

FRAMES = ("world", "body", "heading")
WORLD, BODY, HEADING = kernels.FRAME_WORLD, kernels.FRAME_BODY, kernels.FRAME_HEADING
DEFAULT_HOLD_S = 0.25
_ZERO3 = np.zeros(3)
_ROUTE_KEYS = ("character", "point", "h", "pos_deg", "frame", "hold_s", "torque")


@dataclass(frozen=True)
class Route:
    """Where one device's samples act.

    ``point`` (S_r, m) or ``h``/``pos_deg`` (a body-surface point as for an impact) give the
    default application point (else the centre of mass); ``frame`` the frame of the force
    vector (None: from the device's mount, ``world`` for an unmounted sensor); ``hold_s``
    how long a sample is held without a newer valid one (0: until the next one); ``torque``
    whether the sensor's torque is applied too (as a couple).
    """

    character: int = 0
    point: tuple[float, float, float] | None = None
    h: float | None = None
    pos_deg: float = 0.0
    frame: str | None = None
    hold_s: float = DEFAULT_HOLD_S
    torque: bool = False

    def as_dict(self) -> dict[str, Any]:
        return {k: v for k, v in asdict(self).items() if v is not None}

    def body_point(self, ch: CharacterConfig) -> np.ndarray:
        if self.point is not None:
            return np.asarray(self.point, float)
        if self.h is not None:
            if not 0.0 <= self.h <= ch.height:  # as --impact refuses it
                raise ConfigError(f"route h={self.h:g}: outside the body (0 to "
                                  f"{ch.height:g} m above the soles)")
            return surface_point(ch, self.h, math.radians(self.pos_deg))
        return np.zeros(3)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], where: str, n_characters: int) -> Route:
        """A route from a TOML table or a parsed URL fragment (values may be strings)."""
        unknown = sorted(set(data) - set(_ROUTE_KEYS))
        if unknown:
            raise ConfigError(f"{where}: unknown route key {unknown[0]!r} "
                              f"(keys: {', '.join(_ROUTE_KEYS)})")

        def number(key: str) -> float:
            v = data[key]
            try:
                if isinstance(v, bool):
                    raise ValueError
                x = float(v)
            except (TypeError, ValueError):
                raise ConfigError(f"{where}: {key}={v!r}: must be a number") from None
            if not math.isfinite(x):
                raise ConfigError(f"{where}: {key}={v!r}: must be finite")
            return x

        kw: dict[str, Any] = {}
        if "character" in data:
            c = number("character")
            if c != int(c) or not 0 <= c < n_characters:
                raise ConfigError(f"{where}: character={data['character']!r}: must be a "
                                  f"character index 0 to {n_characters - 1}")
            kw["character"] = int(c)
        if "point" in data:
            v = data["point"]
            parts = v.split(",") if isinstance(v, str) else v
            try:
                pt = tuple(float(p) for p in parts)
            except (TypeError, ValueError):
                pt = ()
            if len(pt) != 3 or not all(math.isfinite(p) for p in pt):
                raise ConfigError(f"{where}: point={v!r}: must be 3 numbers x,y,z (m, in S_r)")
            kw["point"] = pt
        if "h" in data:
            kw["h"] = number("h")
            if kw["h"] < 0:
                raise ConfigError(f"{where}: h={data['h']!r}: must be >= 0 (m above the soles)")
        if "pos_deg" in data:
            kw["pos_deg"] = number("pos_deg")
        if "point" in kw and "h" in kw:
            raise ConfigError(f"{where}: give point or h/pos_deg, not both")
        if "frame" in data:
            if data["frame"] not in FRAMES:
                raise ConfigError(f"{where}: frame={data['frame']!r}: must be one of "
                                  + ", ".join(FRAMES))
            kw["frame"] = data["frame"]
        if "hold_s" in data:
            kw["hold_s"] = number("hold_s")
            if kw["hold_s"] < 0:
                raise ConfigError(f"{where}: hold_s={data['hold_s']!r}: must be >= 0")
        if "torque" in data:
            try:
                kw["torque"] = parse_bool(data["torque"])
            except ValueError:
                raise ConfigError(f"{where}: torque={data['torque']!r}: must be true or "
                                  "false") from None
        return cls(**kw)


def split_fragment(url: str) -> tuple[str, dict[str, str]]:
    """``URL#character=1&h=1.0&pos_deg=30`` -> (URL, {key: value})."""
    base, sep, frag = url.partition("#")
    if not sep:
        return url, {}
    out: dict[str, str] = {}
    for item in filter(None, frag.split("&")):
        key, eq, value = item.partition("=")
        if not eq:
            raise ConfigError(f"--device {url!r}: route item {item!r} is not key=value")
        if key.strip() in out:
            raise ConfigError(f"--device {url!r}: route key {key.strip()!r} given twice")
        out[key.strip()] = value.strip()
    return base, out


class Applied:
    """What the router applied in one tick (world frame). Per route: the force that carries
    its impulse this tick (impulse / dt), its point, whether it acted, its character; per
    character: the totals handed to the world (force, point, residual couple) and whether a
    force or a couple acts on it. ``dt`` is the step the forces act for.

    All of it is one flat array ``buf`` in the layout of sim.kernels.wrench_sum's ``out``
    (the router's kernel writes it; :meth:`of` packs given arrays): the loop records it in
    one compiled call (interact.channels.applied.rows) and the last push copies it whole;
    the properties are views."""

    __slots__ = ("buf", "n_routes", "n", "dt", "acts")

    def __init__(self, buf: np.ndarray, n_routes: int, dt: float, acts: bool) -> None:
        self.buf = buf
        self.n_routes = n_routes
        self.n = (len(buf) - 8 * n_routes) // 10
        self.dt = dt
        self.acts = acts  # whether any character is pushed

    @classmethod
    def of(cls, route_force: np.ndarray, route_point: np.ndarray, route_active: np.ndarray,
           route_character: np.ndarray, force: np.ndarray, point: np.ndarray,
           torque: np.ndarray, dt: float) -> Applied:
        """From its parts: (R, 3), (R, 3), (R,) bool, (R,) int; (N, 3) each."""
        r, n = len(route_force), len(force)
        a = cls(np.zeros(kernels.applied_size(r, n)), r, dt, False)
        w = a.wrench
        w[0], w[1], w[2] = force, point, torque
        pushed = w[::2].any(axis=(0, 2))
        a.buf[9 * n:10 * n] = pushed
        a.acts = bool(pushed.any())
        a.route_force[:], a.route_point[:] = route_force, route_point
        a.buf[10 * n + 6 * r:] = np.concatenate([route_active, route_character])
        return a

    @property
    def wrench(self) -> np.ndarray:
        """(3, N, 3): force, point and torque stacked."""
        return self.buf[:9 * self.n].reshape(3, self.n, 3)

    @property
    def force(self) -> np.ndarray:
        return self.wrench[0]

    @property
    def point(self) -> np.ndarray:
        return self.wrench[1]

    @property
    def torque(self) -> np.ndarray:
        """(N, 3) residual couple + applied sensor torques."""
        return self.wrench[2]

    @property
    def pushed(self) -> np.ndarray:
        """(N,) bool: the characters a force or a couple acts on."""
        return self.buf[9 * self.n:10 * self.n] != 0.0

    def _routes(self, k: int, width: int) -> np.ndarray:
        at = 10 * self.n + k * self.n_routes
        return self.buf[at:at + width * self.n_routes]

    @property
    def route_force(self) -> np.ndarray:
        return self._routes(0, 3).reshape(self.n_routes, 3)

    @property
    def route_point(self) -> np.ndarray:
        return self._routes(3, 3).reshape(self.n_routes, 3)

    @property
    def route_active(self) -> np.ndarray:
        return self._routes(6, 1) != 0.0

    @property
    def route_character(self) -> np.ndarray:
        return self._routes(7, 1).astype(np.int64)

    @property
    def route_impulse(self) -> np.ndarray:
        """(R, 3) N s: what each route gave the world this tick."""
        return self.route_force * self.dt

    @property
    def impulse(self) -> np.ndarray:
        """(N, 3) N s: what each character received this tick."""
        return self.force * self.dt


@dataclass
class RouteCounters:
    applied: int = 0  # valid samples integrated into the world's impulse
    invalid: int = 0  # invalid samples seen (never applied)
    rejected: int = 0  # valid samples that named no character of this world
    nonfinite: int = 0  # samples or ticks whose force or point was not finite (dropped)
    expired: int = 0  # holds that ran out (no valid sample for hold_s)


@dataclass(eq=False)
class _Held:
    """A route's sample, resolved: what acts, in which frame, where, from when until when."""

    force: Vec  # in ``frame`` (Python floats, as every vector here: Router.apply)
    torque: Vec
    frame: int
    point: Vec  # S_r; replaced once ``pending`` (a world point) is attached
    pending: Vec | None
    char: int
    impact: int  # mock impact index, -1 none
    t_ns: int  # when it began (its arrival, on the loop clock)
    until_ns: float  # when its hold runs out (inf: never)
    frozen: tuple[list, list] | None = None  # an impact's heading frame, frozen at its start
    key: tuple = ()  # samples with equal keys act alike: their impulses add before the frame
    piece: bytes | None = None  # its packed piece for a whole step, once it has one that
    # stays (no world point to attach, no heading to follow): Router.apply's steady ticks

    def __post_init__(self) -> None:
        where = ("w", id(self)) if self.pending is not None else tuple(self.point)
        self.key = self.frame, self.char, self.impact, where

    def acting_ns(self, a: int, b: int) -> int:
        """How long of [a, b) it acts (signed: negative when b < a)."""
        lo, hi = self.t_ns, self.until_ns
        return int(min(max(b, lo), hi) - min(max(a, lo), hi))


class Router:
    """Each route's samples as a force signal, integrated into the world's steps.

    A valid sample acts from its arrival until the next valid one (sample-and-hold, for at
    most ``hold_s``), so a route is a piecewise-constant force over the loop's clock, and
    each step gets that signal's impulse: the router integrates it up to the end of the
    step (the newest sample, held, for one ``dt`` past the later of the previous step's end
    and that sample) and hands the world impulse / dt. A backlog (the loop was late, ticks
    were dropped) is therefore consumed in the next tick, all of its impulse, and a sample
    that arrives after the step that covered its time was integrated with the one before it
    gets that difference back in the next step: the world receives the device's impulse
    whatever the loop's timing. Everything is in integer ns of sample times and ticks, so a
    replay that feeds the same samples to the same ticks integrates the same bits.
    """

    def __init__(self, ch: CharacterConfig, n_characters: int, routes: Sequence[Route],
                 default_frames: Sequence[str], dt: float) -> None:
        self.ch = ch
        self.n = n_characters
        self.dt = dt
        self.dt_ns = round(dt * 1e9)
        self.routes = list(routes)
        r = len(self.routes)
        self.route_char = np.array([x.character for x in self.routes], dtype=np.int64)
        points = []
        for i, x in enumerate(self.routes):
            try:
                points.append(x.body_point(ch))
            except ConfigError as exc:
                raise ConfigError(f"device {i}: {exc}") from None
        self.route_point = np.array(points).reshape(r, 3)
        self.route_frame = np.array([FRAMES.index(x.frame or f) for x, f in
                                     zip(self.routes, default_frames, strict=True)], np.int64)
        self.hold_ns = [x.hold_s * 1e9 if x.hold_s > 0 else math.inf for x in self.routes]
        self.use_torque = [x.torque for x in self.routes]
        self.held: list[_Held | None] = [None] * r
        self.char = self.route_char.copy()  # the character each route pushes now
        self._tau = [0] * r  # ns: each route's signal is integrated up to here
        self._step_end = [0] * r  # ns: where the last step's integration ended
        # this tick's impulse per route: geometry key -> {held sample: ns it acted}
        self._acc: list[dict[tuple, dict[_Held, int]]] = [{} for _ in range(r)]
        self._geometry: dict[tuple[float, float, float], tuple[np.ndarray, np.ndarray]] = {}
        self.counters = [RouteCounters() for _ in range(r)]
        self._world_loaded = False
        self._size = kernels.applied_size(r, n_characters)
        self._grow(max(4, r))  # the tick's pieces, rows of sim.kernels' PC_* columns
        n = n_characters  # the kernel compiled (or loaded) now, never in a live tick
        kernels.compile_for(kernels.wrench_sum, (
            np.zeros((n, 3)), np.zeros((n, 3, 3)), self._pieces, 0, self.char,
            np.empty(self._size), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))),
            strided=(0, 1))

    def _grow(self, rows: int) -> None:
        """Room for ``rows`` pieces (the rows so far kept): packed from Python floats with
        ``struct`` into a buffer that the kernel reads as an array (no numpy call per row)."""
        old = getattr(self, "_piece_bytes", b"")
        self._piece_bytes = bytearray(rows * _PIECE.size)
        self._piece_bytes[:len(old)] = old
        self._pieces = np.frombuffer(self._piece_bytes).reshape(rows, kernels.PC_WIDTH)

    @property
    def active(self) -> np.ndarray:
        """(R,) whether each route holds a sample."""
        return np.array([h is not None for h in self.held], bool)

    def start(self, t0_ns: int) -> None:
        """The loop's clock starts at ``t0_ns`` (on the samples' clock): the first step
        integrates up to ``t0_ns + dt``, however long before it a device began to deliver
        (live stamps are absolute, a replay's relative to the start: both agree)."""
        self._tau = [t0_ns] * len(self.routes)
        self._step_end = [t0_ns] * len(self.routes)

    def world_replaced(self) -> None:
        """The world was rebuilt (a reset): none of the forces handed to the old one are in
        the new one. What the routes hold stays held."""
        self._world_loaded = False

    # -- input ----------------------------------------------------------------------------
    def consume(self, i: int, samples: Sequence[Any]) -> None:
        """Take route ``i``'s samples of this tick (oldest first): each valid one ends the
        one before it, whose impulse up to then is kept for this tick's step."""
        c = self.counters[i]
        for s in samples:
            if not s.valid:
                c.invalid += 1
                continue
            old = self.held[i]
            t = int(s.t_arrival_ns)
            if old is not None:
                t = max(t, old.t_ns)  # arrival stamps never run backwards for a route
            new = self._resolve(i, s, t, old)
            if new is None:
                continue
            if old is not None:
                self._integrate(i, old, self._tau[i], t)
            self._tau[i] = t
            self.held[i] = new
            self.char[i] = new.char
            c.applied += 1

    def release(self, i: int) -> None:
        """Drop route ``i``'s held force now (its device disconnected); what it gave up to
        now still reaches the next step."""
        self.held[i] = None

    def skip(self) -> None:
        """A tick whose world does not step (paused): the signals run on, unapplied."""
        for i in range(len(self.routes)):
            self._advance(i)
            self._acc[i].clear()

    def _resolve(self, i: int, s: Any, t: int, old: _Held | None) -> _Held | None:
        """What sample ``s`` asks for, or None (rejected or not finite: counted)."""
        ex = s.extras
        c = self.counters[i]
        char = ex.get("character", int(self.route_char[i]))
        if isinstance(char, bool) or not isinstance(char, int | np.integer) \
                or not 0 <= char < self.n:
            c.rejected += 1
            return None
        force = np.asarray(s.force, float)
        frame = int(self.route_frame[i])
        point = self.route_point[i]
        pending = None
        impact = -1
        if "impact" in ex and "dir_deg" in ex:
            impact = int(ex["impact"])
            point, direction = self._impact_geometry(ex)
            mag = float(ex.get("magnitude", 0.0))
            norm = float(np.linalg.norm(force))
            # the sim's direction, the sample's magnitude (a square pulse is exactly `mag`)
            profile = norm / mag if mag > 0 else 0.0
            if abs(profile - 1.0) < 1e-9:
                profile = 1.0
            force = (mag * profile) * direction
            frame = HEADING
        else:
            if "frame" in ex:
                if ex["frame"] not in FRAMES:
                    c.rejected += 1
                    return None
                frame = FRAMES.index(ex["frame"])
            if "point_body" in ex:
                point = np.asarray(ex["point_body"], float).reshape(3)
            elif "point_world" in ex:
                pending = np.asarray(ex["point_world"], float).reshape(3)
            elif "h" in ex:
                point = surface_point(self.ch, float(ex["h"]),
                                      math.radians(float(ex.get("pos_deg", 0.0))))
        torque = np.asarray(getattr(s, "torque", _ZERO3), float)
        # one sum: NaN and inf survive it (and a finite sum past 1e308 N is no force either)
        total = float(force.sum() + torque.sum() + point.sum())
        if not math.isfinite(total + (0.0 if pending is None else float(pending.sum()))):
            c.nonfinite += 1
            return None
        frozen = None
        if impact >= 0 and old is not None and old.impact == impact and old.char == char:
            frozen = old.frozen  # the same impact goes on in the heading it started in
        return _Held(force.tolist(), torque.tolist(), frame, point.tolist(),
                     None if pending is None else pending.tolist(), int(char), impact, t,
                     t + self.hold_ns[i], frozen)

    def _integrate(self, i: int, h: _Held, a: int, b: int) -> None:
        """Add what ``h`` gives over [a, b) (signed) to route ``i``'s impulse of this tick."""
        self._add(i, h, h.acting_ns(a, b))

    def _add(self, i: int, h: _Held, ns: int) -> None:
        """Add ``h`` acting ``ns`` to route ``i``'s impulse of this tick."""
        if ns == 0:
            return
        parts = self._acc[i].setdefault(h.key, {})
        parts[h] = parts.get(h, 0) + ns  # integer ns: a sample held a whole step weighs 1.0

    def _advance(self, i: int) -> int:
        """Carry route ``i``'s held sample to the end of this step, letting go of an expired
        one: how long it acted in the step (ns; 0 when none is held)."""
        h = self.held[i]
        if h is None:
            return 0
        end = max(self._step_end[i], self._tau[i]) + self.dt_ns
        ns = h.acting_ns(self._tau[i], end)
        self._tau[i] = self._step_end[i] = end
        if end >= h.until_ns:
            self.counters[i].expired += 1
            self.held[i] = None
        return ns

    def _impact_geometry(self, ex: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        key = (float(ex["h"]), float(ex["pos_deg"]), float(ex["dir_deg"]))
        if key not in self._geometry:
            imp = Impact(at=0.0, force=1.0, duration=1.0, h=key[0], pos_deg=key[1],
                         dir_deg=key[2])
            self._geometry[key] = impact_geometry(self.ch, imp)
        return self._geometry[key]

    # -- output ---------------------------------------------------------------------------
    def apply(self, world: Any, state: CharacterState | Kinematics) -> Applied | None:
        """Hand this step its forces (each route's impulse / dt) on ``world`` (into its
        ``held_force``, ``held_point`` and ``held_torque``); None when nothing acts (and
        nothing did). ``state``: where the characters are (their ``r``, ``rot`` and ``quat``;
        the loop passes ``world.kinematics``). A tick's impulses are Python floats, packed as
        pieces (route, character, force and torque in their frame, body point) for one
        kernel call that puts them in the world, sums them per route and per character and
        holds the wrench on the world (sim.kernels.wrench_sum): a numpy call costs a
        microsecond hot, several between sleeps, so a tick makes two."""
        dt_ns = self.dt_ns
        k = 0
        for i, acc in enumerate(self._acc):
            h = self.held[i]
            ns = self._advance(i)
            if h is not None:
                if ns == dt_ns and not acc and h.piece is not None:
                    k = self._put(k, h.piece)  # held through the step, as in a whole one before
                    continue
                self._add(i, h, ns)
            if not acc:
                continue
            torque = self.use_torque[i]
            for parts in acc.values():
                f = tq = _ZERO
                for h, ns in parts.items():
                    if ns:
                        w = ns / dt_ns
                        f = _axpy(f, h.force, w)
                        if torque:
                            tq = _axpy(tq, h.torque, w)
                if any(f) or (torque and any(tq)):  # h: the group's geometry
                    k = self._pack(k, i, h, f, tq, state)
                    if len(parts) == 1 and ns == dt_ns and (h.frame != HEADING or h.frozen):
                        h.piece = bytes(self._piece_bytes[(k - 1) * _PIECE.size:
                                                          k * _PIECE.size])
            acc.clear()
        if k:
            out = np.empty(self._size)
            code = kernels.wrench_sum(state.r, state.rot, self._pieces, k, self.char, out,
                                      world.held_force, world.held_point, world.held_torque)
            if code & kernels.W_DROPPED:
                for row in self._pieces[:k].tolist():
                    if row[kernels.PC_DROPPED]:
                        self.counters[int(row[kernels.PC_ROUTE])].nonfinite += 1
            if code & kernels.W_NOT_FINITE:  # each piece is finite, their sum is not
                raise ValueError("external force, point or torque is not finite")
            if not code & kernels.W_NONE:
                self._world_loaded = True
                return Applied(out, len(self.routes), self.dt, bool(code & kernels.W_ACTS))
        if self._world_loaded:
            world.clear_external_forces()
            self._world_loaded = False
            out = np.zeros(self._size)
            out[self._size - len(self.routes):] = self.char
            return Applied(out, len(self.routes), self.dt, False)
        return None

    def _pack(self, k: int, i: int, h: _Held, f: Vec, tq: Vec,
              state: CharacterState | Kinematics) -> int:
        """Write route ``i``'s piece (``h``'s geometry, force ``f`` and torque ``tq`` in its
        frame) as row ``k`` of the tick's pieces; the number of rows now."""
        ci = h.char
        if h.pending is not None:  # attach the world point to the body where it is now
            rot, r = state.rot[ci].tolist(), state.r[ci].tolist()
            d = _sub(h.pending, r)
            h.point = [rot[0][a] * d[0] + rot[1][a] * d[1] + rot[2][a] * d[2]
                       for a in range(3)]  # rot.T @ d
            h.pending = None
        exc = ezc = _ZERO
        if h.frame == HEADING:
            if h.impact >= 0:
                if h.frozen is None:
                    h.frozen = self._heading(state, ci)
                exc, ezc = h.frozen
            else:
                exc, ezc = self._heading(state, ci)
        _PIECE.pack_into(self._piece_bytes, self._room(k), i, ci, h.frame, *f, *tq,
                         *h.point, *exc, *ezc, 0.0)
        return k + 1

    def _put(self, k: int, piece: bytes) -> int:
        """A packed piece as row ``k`` (:meth:`_pack`'s, kept); the number of rows now."""
        at = self._room(k)
        self._piece_bytes[at:at + _PIECE.size] = piece
        return k + 1

    def _room(self, k: int) -> int:
        """Where row ``k`` of the tick's pieces starts (bytes), the buffer grown to hold it."""
        if k == len(self._pieces):
            self._grow(2 * k)
        return k * _PIECE.size

    @staticmethod
    def _heading(state: CharacterState | Kinematics, ci: int) -> tuple[list, list]:
        """The heading frame's x and z axes of character ``ci`` now (world frame)."""
        exc, ezc = heading_frame(heading_angle(state.quat[ci:ci + 1]))
        return exc[0].tolist(), ezc[0].tolist()


_PIECE = struct.Struct(f"={kernels.PC_WIDTH}d")  # one row of the pieces, native doubles

Vec = Sequence[float]  # a 3-vector as Python floats (the router's per-tick arithmetic)
_ZERO = (0.0, 0.0, 0.0)


def _sub(a: Vec, b: Vec) -> Vec:
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def _axpy(a: Vec, b: Vec, w: float) -> Vec:
    """a + b w."""
    return a[0] + b[0] * w, a[1] + b[1] * w, a[2] + b[2] * w


