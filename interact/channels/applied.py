"""``/forces/applied``: per tick while anything acts, each route's world force and point, and
each character's total (force, point, residual couple) as handed to the world, with the
impulse (N s, world frame) each gave and received in that step: the force that carries a
route's impulse over the step, so a late tick's forces are larger and their impulses add up
to the device's (interact.router)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from interact.channels.base import INT, TICK, VEC3, Channel, Rows, T, record, schema
from interact.router import Applied

IMPULSE = {**VEC3, "description": "N s, world frame: force x the step"}
ROUTE, CHARACTER, NOTHING = range(3)  # what a row is: a route's entry, a character's, neither
ROWS = Rows([("tick", "i8", ()), ("t", "f8", ()), ("entry", "u1", ()), ("index", "i4", ()),
             ("character", "i4", ()), ("force", "f8", (3,)), ("point", "f8", (3,)),
             ("torque", "f8", (3,)), ("impulse", "f8", (3,))])
_ZERO = [0.0, 0.0, 0.0]


def _from_rows(arr: np.ndarray, side: list[Any]) -> list[dict[str, Any]]:
    """One message per tick: its rows, in order."""
    out: list[dict[str, Any]] = []
    cols = {k: arr[k].tolist() for k in arr.dtype.names}
    for j in range(len(arr)):
        tick = cols["tick"][j]
        if not out or out[-1]["tick"] != tick:
            out.append({"t": cols["t"][j], "tick": tick, "routes": [], "characters": []})
        m, entry = out[-1], cols["entry"][j]
        if entry == ROUTE:
            m["routes"].append({"device": cols["index"][j], "character": cols["character"][j],
                                "force": cols["force"][j], "point": cols["point"][j],
                                "impulse": cols["impulse"][j]})
        elif entry == CHARACTER:
            m["characters"].append({"id": cols["index"][j], "force": cols["force"][j],
                                    "point": cols["point"][j], "torque": cols["torque"][j],
                                    "impulse": cols["impulse"][j]})
    return out


CHANNEL = Channel("/forces/applied", schema("interact.AppliedForces", {
    "t": T, "tick": TICK,
    "routes": {"type": "array", "items": record({
        "device": INT, "character": INT, "force": VEC3, "point": VEC3, "impulse": IMPULSE},
        ["device", "character", "force", "point"])},
    "characters": {"type": "array", "items": record({
        "id": INT, "force": VEC3, "point": VEC3, "torque": VEC3, "impulse": IMPULSE},
        ["id", "force", "point", "torque"])},
}, ["t", "tick", "routes", "characters"]), ROWS, _from_rows)


def rows(a: Applied, tick: int, t: float) -> list[tuple]:
    """The tick's flat rows of :data:`ROWS`: one per active route and per character acted on
    (one saying neither when nothing acts); they decode to the tick's message (its JSON schema).
    Read as Python floats in two calls (the loop writes them every tick); a float's product
    with ``dt`` is numpy's to the bit."""
    out = []
    dt = a.dt
    route_f, route_p = a.route_force.tolist(), a.route_point.tolist()
    for i, active in enumerate(a.route_active.tolist()):
        if not active:
            continue
        f = route_f[i]
        out.append((tick, t, ROUTE, i, int(a.route_character[i]), *f, *route_p[i], *_ZERO,
                    f[0] * dt, f[1] * dt, f[2] * dt))
    force, point, torque = a.wrench.tolist()
    n = len(force)  # a few characters: each looked at; many: those numpy finds pushed
    for c in range(n) if n <= 4 else np.flatnonzero(a.pushed).tolist():
        f, tq = force[c], torque[c]
        if any(f) or any(tq):
            out.append((tick, t, CHARACTER, c, c, *f, *point[c], *tq,
                        f[0] * dt, f[1] * dt, f[2] * dt))
    return out or [(tick, t, NOTHING, -1, -1, *_ZERO, *_ZERO, *_ZERO, *_ZERO)]


def character_forces(messages: Sequence[dict[str, Any]],
                     n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ticks (A,) and each character's total force and point (A, n, 3); characters beyond
    ``n`` are left out."""
    ticks = np.array([m["tick"] for m in messages], np.int64)
    force, point = np.zeros((len(messages), n, 3)), np.zeros((len(messages), n, 3))
    for k, m in enumerate(messages):
        for c in m["characters"]:
            if c["id"] < n:
                force[k, c["id"]], point[k, c["id"]] = c["force"], c["point"]
    return ticks, force, point
