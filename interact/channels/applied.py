"""``/forces/applied``: per tick while anything acts, each route's world force and point, and
each character's total (force, point, residual couple) as handed to the world, with the
impulse (N s, world frame) each gave and received in that step: the force that carries a
route's impulse over the step, so a late tick's forces are larger and their impulses add up
to the device's (interact.router)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numba import njit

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


def rows(a: Applied, tick: int, t: float) -> np.ndarray:
    """The tick's rows of :data:`ROWS`: one per active route and per character acted on
    (one saying neither when nothing acts); they decode to the tick's message (its JSON schema).
    Compiled (one call per tick: the loop writes them every tick); a force's product with
    ``dt`` is numpy's to the bit."""
    out = np.empty(a.n_routes + max(a.n, 1), ROWS.dtype)
    m = _fill(a.buf, a.n_routes, tick, t, a.dt, out)
    return out if m == len(out) else out[:m]  # every route and character acts: no slice


def load_kernel() -> None:
    """Compile :func:`rows`' kernel now (or load it from numba's disk cache), before the
    loop's first tick: a recording session does so when it is built."""
    from sim.kernels import compile_for

    compile_for(_fill, (np.zeros(18), 1, 0, 0.0, 0.001, np.empty(2, ROWS.dtype)))


@njit(cache=True)
def _fill(buf, n_routes, tick, t, dt, out) -> int:
    """:func:`rows` into ``out``, from :class:`Applied`'s ``buf``; how many."""
    r = n_routes
    n = (len(buf) - 8 * r) // 10
    at = 10 * n
    m = 0
    for i in range(r):
        if buf[at + 6 * r + i] == 0.0:
            continue
        row = out[m]
        row.entry, row.index, row.character = ROUTE, i, int(buf[at + 7 * r + i])
        for k in range(3):
            f = buf[at + 3 * i + k]
            row.force[k], row.point[k] = f, buf[at + 3 * (r + i) + k]
            row.torque[k], row.impulse[k] = 0.0, f * dt
        m += 1
    for c in range(n):
        if buf[9 * n + c] == 0.0:
            continue
        row = out[m]
        row.entry, row.index, row.character = CHARACTER, c, c
        for k in range(3):
            f = buf[3 * c + k]
            row.force[k], row.point[k] = f, buf[3 * (n + c) + k]
            row.torque[k], row.impulse[k] = buf[3 * (2 * n + c) + k], f * dt
        m += 1
    if m == 0:
        row = out[0]
        row.entry, row.index, row.character = NOTHING, -1, -1
        for k in range(3):
            row.force[k] = row.point[k] = row.torque[k] = row.impulse[k] = 0.0
        m = 1
    for j in range(m):
        out[j].tick, out[j].t = tick, t
    return m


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
