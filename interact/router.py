"""The router: which device sample becomes which force, on which character, at which point.

Every device of a session has a :class:`Route` (from its ``--device URL#...`` fragment or a
``[[device]]`` table of the session config). Each loop tick the router takes, per device,
the newest *valid* sample that arrived (invalid ones are counted, never applied), holds it
until the next one (sample-and-hold, for at most ``hold_s`` of loop time), turns it into a
world-frame force at a world point on the character's body, and hands the per-character
totals to :meth:`sim.world.World.set_external_force` (plus the residual couple, when several
devices push one character, to :meth:`~sim.world.World.set_external_torque`).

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
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from common.configfile import parse_bool
from common.errors import ConfigError
from sim.config import CharacterConfig
from sim.impacts import Impact, impact_geometry, surface_point
from sim.state import CharacterState, heading_angle, heading_frame

FRAMES = ("world", "body", "heading")
WORLD, BODY, HEADING = range(3)
DEFAULT_HOLD_S = 0.25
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
            return surface_point(ch, self.h, math.radians(self.pos_deg))[0]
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


@dataclass
class Applied:
    """What the router applied in one tick (world frame). Per route: force, point, whether
    it acted; per character: the totals handed to the world."""

    route_force: np.ndarray  # (R, 3)
    route_point: np.ndarray  # (R, 3)
    route_active: np.ndarray  # (R,) bool
    route_character: np.ndarray  # (R,) int
    force: np.ndarray  # (N, 3)
    point: np.ndarray  # (N, 3)
    torque: np.ndarray  # (N, 3) residual couple + applied sensor torques


@dataclass
class RouteCounters:
    applied: int = 0  # samples that became the held force
    invalid: int = 0  # invalid samples seen (never applied)
    rejected: int = 0  # valid samples that named no character of this world
    nonfinite: int = 0  # ticks a computed force or point was not finite (dropped)
    expired: int = 0  # holds that ran out (no valid sample for hold_s)


class Router:
    """Sample-and-hold from R force routes to N characters; vectorised where it matters."""

    def __init__(self, ch: CharacterConfig, n_characters: int, routes: Sequence[Route],
                 default_frames: Sequence[str]) -> None:
        self.ch = ch
        self.n = n_characters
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
        self.hold_s = np.array([x.hold_s for x in self.routes], float)
        self.use_torque = np.array([x.torque for x in self.routes], bool)
        # the held sample of each route
        self.active = np.zeros(r, bool)
        self.force = np.zeros((r, 3))
        self.torque = np.zeros((r, 3))
        self.point_body = np.zeros((r, 3))
        self.frame = np.zeros(r, np.int64)
        self.char = np.zeros(r, np.int64)
        self.t_valid = np.full(r, -np.inf)
        self.impact = np.full(r, -1, np.int64)  # mock impact index held, -1 none
        self.frozen = np.zeros((r, 2, 3))  # heading frame frozen at an impact's start
        self._pending_world_point: dict[int, np.ndarray] = {}
        self._geometry: dict[tuple[float, float, float], tuple[np.ndarray, np.ndarray]] = {}
        self.counters = [RouteCounters() for _ in range(r)]
        self._world_loaded = False

    def world_replaced(self) -> None:
        """The world was rebuilt (a reset): none of the forces handed to the old one are in
        the new one. What the routes hold stays held."""
        self._world_loaded = False

    # -- input ----------------------------------------------------------------------------
    def consume(self, i: int, samples: Sequence[Any], t: float) -> None:
        """Take route ``i``'s samples of this tick; the newest valid one is held from ``t``."""
        c = self.counters[i]
        newest = None
        for s in reversed(samples):
            if s.valid:
                newest = s
                break
        c.invalid += sum(1 for s in samples if not s.valid)
        if newest is not None:
            self._take(i, newest, t)

    def release(self, i: int) -> None:
        """Drop route ``i``'s held force now (its device disconnected)."""
        self.active[i] = False
        self.impact[i] = -1
        self._pending_world_point.pop(i, None)

    def _take(self, i: int, s: Any, t: float) -> None:
        ex = s.extras
        c = self.counters[i]
        char = ex.get("character", self.route_char[i])
        if isinstance(char, bool) or not isinstance(char, int | np.integer) \
                or not 0 <= char < self.n:
            c.rejected += 1
            return
        force = np.asarray(s.force, float)
        frame = self.route_frame[i]
        point = self.route_point[i]
        self._pending_world_point.pop(i, None)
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
            if impact != self.impact[i] or char != self.char[i]:
                self.frozen[i, 0, 0] = np.nan  # freeze the heading at the next apply
        else:
            if "frame" in ex:
                if ex["frame"] not in FRAMES:
                    c.rejected += 1
                    return
                frame = FRAMES.index(ex["frame"])
            if "point_body" in ex:
                point = np.asarray(ex["point_body"], float).reshape(3)
            elif "point_world" in ex:
                self._pending_world_point[i] = np.asarray(ex["point_world"], float).reshape(3)
            elif "h" in ex:
                point = surface_point(self.ch, float(ex["h"]),
                                      math.radians(float(ex.get("pos_deg", 0.0))))[0]
        self.force[i] = force
        self.torque[i] = np.asarray(getattr(s, "torque", np.zeros(3)), float)
        self.point_body[i] = point
        self.frame[i] = frame
        self.char[i] = char
        self.impact[i] = impact
        self.t_valid[i] = t
        self.active[i] = True
        c.applied += 1

    def _impact_geometry(self, ex: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        key = (float(ex["h"]), float(ex["pos_deg"]), float(ex["dir_deg"]))
        if key not in self._geometry:
            imp = Impact(at=0.0, force=1.0, duration=1.0, h=key[0], pos_deg=key[1],
                         dir_deg=key[2])
            self._geometry[key] = impact_geometry(self.ch, imp)
        return self._geometry[key]

    # -- output ---------------------------------------------------------------------------
    def apply(self, world: Any, state: CharacterState, t: float) -> Applied | None:
        """Hand this tick's forces to ``world``; None when nothing acts (and nothing did)."""
        hold = self.hold_s
        expired = self.active & (hold > 0) & (t - self.t_valid > hold + 1e-12)
        for i in np.flatnonzero(expired):
            self.counters[i].expired += 1
            self.release(int(i))
        act = np.flatnonzero(self.active & self.force.any(axis=1)
                             | self.active & self.use_torque & self.torque.any(axis=1))
        if len(act) == 0:
            if self._world_loaded:
                world.clear_external_forces()
                self._world_loaded = False
                return self._empty()
            return None
        r = len(self.routes)
        f_w = np.zeros((r, 3))
        p_w = np.zeros((r, 3))
        tq_w = np.zeros((r, 3))
        ok = np.zeros(r, bool)
        for i in act.tolist():
            ci = self.char[i]
            rot = state.rot[ci]
            pending = self._pending_world_point.pop(i, None)
            if pending is not None:  # attach the world point to the body where it is now
                self.point_body[i] = rot.T @ (pending - state.r[ci])
            f = self.force[i]
            if self.frame[i] == BODY:
                f = rot @ f
                tq = rot @ self.torque[i]
            elif self.frame[i] == HEADING:
                if self.impact[i] >= 0:
                    if np.isnan(self.frozen[i, 0, 0]):
                        exc, ezc = heading_frame(heading_angle(state.quat[ci:ci + 1]))
                        self.frozen[i] = exc[0], ezc[0]
                    exc, ezc = self.frozen[i]
                else:
                    e = heading_frame(heading_angle(state.quat[ci:ci + 1]))
                    exc, ezc = e[0][0], e[1][0]
                f_xz = f[0] * exc + f[2] * ezc
                f = f_xz + np.array([0.0, f[1], 0.0]) if f[1] else f_xz
                t0 = self.torque[i]
                tq = t0[0] * exc + t0[2] * ezc + np.array([0.0, t0[1], 0.0])
            else:
                tq = self.torque[i]
            p = state.r[ci] + rot @ self.point_body[i]
            if not (np.isfinite(f).all() and np.isfinite(p).all() and np.isfinite(tq).all()):
                self.counters[i].nonfinite += 1
                continue
            f_w[i], p_w[i], ok[i] = f, p, True
            if self.use_torque[i]:
                tq_w[i] = tq
        return self._load(world, state, f_w, p_w, tq_w, ok)

    def _load(self, world: Any, state: CharacterState, f_w: np.ndarray, p_w: np.ndarray,
              tq_w: np.ndarray, ok: np.ndarray) -> Applied:
        n = self.n
        idx = np.flatnonzero(ok)
        chars = self.char[idx]
        force = np.zeros((n, 3))
        point = np.zeros((n, 3))
        torque = np.zeros((n, 3))
        np.add.at(force, chars, f_w[idx])
        np.add.at(torque, chars, tq_w[idx])
        counts = np.bincount(chars, minlength=n)
        single = counts == 1
        point[chars[single[chars]]] = p_w[idx[single[chars]]]
        for c in np.flatnonzero(counts > 1).tolist():
            # several pushes on one character: the resultant at the magnitude-weighted mean
            # point, and the couple that makes the total torque about the centre exact
            mine = idx[chars == c]
            w = np.linalg.norm(f_w[mine], axis=1)
            point[c] = (w @ p_w[mine]) / w.sum() if w.sum() > 0 else p_w[mine].mean(axis=0)
            r = state.r[c]
            torque[c] += (np.cross(p_w[mine] - r, f_w[mine]).sum(axis=0)
                          - np.cross(point[c] - r, force[c]))
        ids = np.arange(n)
        world.set_external_force(ids, force, point)
        world.set_external_torque(ids, torque)
        self._world_loaded = True
        return Applied(route_force=f_w, route_point=p_w, route_active=ok,
                       route_character=self.char.copy(), force=force, point=point,
                       torque=torque)

    def _empty(self) -> Applied:
        r, n = len(self.routes), self.n
        return Applied(route_force=np.zeros((r, 3)), route_point=np.zeros((r, 3)),
                       route_active=np.zeros(r, bool), route_character=self.char.copy(),
                       force=np.zeros((n, 3)), point=np.zeros((n, 3)), torque=np.zeros((n, 3)))
