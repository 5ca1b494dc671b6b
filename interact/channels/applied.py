"""``/forces/applied``: per tick while anything acts, each route's world force and point, and
each character's total (force, point, residual couple) as handed to the world, with the
impulse (N s, world frame) each gave and received in that step: the force that carries a
route's impulse over the step, so a late tick's forces are larger and their impulses add up
to the device's (interact.router)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from interact.channels.base import INT, TICK, VEC3, Channel, T, record, schema
from interact.router import Applied

IMPULSE = {**VEC3, "description": "N s, world frame: force x the step"}
CHANNEL = Channel("/forces/applied", schema("interact.AppliedForces", {
    "t": T, "tick": TICK,
    "routes": {"type": "array", "items": record({
        "device": INT, "character": INT, "force": VEC3, "point": VEC3, "impulse": IMPULSE},
        ["device", "character", "force", "point"])},
    "characters": {"type": "array", "items": record({
        "id": INT, "force": VEC3, "point": VEC3, "torque": VEC3, "impulse": IMPULSE},
        ["id", "force", "point", "torque"])},
}, ["t", "tick", "routes", "characters"]))


def message(a: Applied, tick: int, t: float) -> dict[str, Any]:
    """The active routes and the characters something acts on."""
    act = np.flatnonzero(a.route_active).tolist()
    rf, rp, rj = a.route_force.tolist(), a.route_point.tolist(), a.route_impulse.tolist()
    chars = np.flatnonzero(a.force.any(axis=1) | a.torque.any(axis=1)).tolist()
    f, p, tq, j = a.force.tolist(), a.point.tolist(), a.torque.tolist(), a.impulse.tolist()
    return {"t": t, "tick": tick,
            "routes": [{"device": i, "character": int(a.route_character[i]), "force": rf[i],
                        "point": rp[i], "impulse": rj[i]} for i in act],
            "characters": [{"id": c, "force": f[c], "point": p[c], "torque": tq[c],
                            "impulse": j[c]} for c in chars]}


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
