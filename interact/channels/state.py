"""``/characters/state``: R = (r, θ, ṙ, θ̇), orientation, controller state and behaviour of
every character, at ``state_rate_hz``; and what the physics overlay draws (sim.contacts): the
floor's centre of pressure ``cop`` (x, z) and normal force ``floor_fn``, the stance ``foot``
(x, z), and the character's ``contact_points`` with the normal ``contact_forces`` on it there.
Recordings made before those fields read without them."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from interact.channels.base import (
    INT,
    NUMBER,
    STRING,
    TICK,
    VEC3,
    VEC4,
    Channel,
    Rows,
    T,
    record,
    schema,
)
from sim.contacts import CONTACT_SLOTS, Contacts
from sim.state import BEHAVIOR_NAMES, STATE_NAMES, CharacterState

ROWS = Rows([("tick", "i8", ()), ("t", "f8", ()), ("sim_time", "f8", ()), ("id", "i4", ()),
             ("r", "f8", (3,)), ("rdot", "f8", (3,)), ("theta", "f8", (3,)),
             ("theta_dot", "f8", (3,)), ("quat", "f8", (4,)), ("state", "u1", ()),
             ("behavior", "u1", ()), ("cop", "f8", (2,)), ("floor_fn", "f8", ()),
             ("foot", "f8", (2,)), ("contact_points", "f8", (CONTACT_SLOTS, 3)),
             ("contact_forces", "f8", (CONTACT_SLOTS, 3))])
CONTACT_FIELDS = ("cop", "floor_fn", "foot", "contact_points", "contact_forces")


def _from_rows(arr: np.ndarray, side: list[Any]) -> list[dict[str, Any]]:
    """One message per tick, its characters in order."""
    out: list[dict[str, Any]] = []
    cols = {k: arr[k].tolist() for k in arr.dtype.names}
    extra = [k for k in CONTACT_FIELDS if k in cols]  # none in files made before them
    for j in range(len(arr)):
        tick = cols["tick"][j]
        if not out or out[-1]["tick"] != tick:
            out.append({"t": cols["t"][j], "tick": tick, "sim_time": cols["sim_time"][j],
                        "characters": []})
        out[-1]["characters"].append({
            "id": cols["id"][j], "r": cols["r"][j], "rdot": cols["rdot"][j],
            "theta": cols["theta"][j], "theta_dot": cols["theta_dot"][j],
            "quat": cols["quat"][j], "state": STATE_NAMES[cols["state"][j]],
            "behavior": BEHAVIOR_NAMES[cols["behavior"][j]], **{k: cols[k][j] for k in extra}})
    return out


VEC2 = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
SLOTS3 = {"type": "array", "items": VEC3, "minItems": CONTACT_SLOTS, "maxItems": CONTACT_SLOTS}
CHANNEL = Channel("/characters/state", schema("interact.CharacterStates", {
    "t": T, "tick": TICK, "sim_time": NUMBER,
    "characters": {"type": "array", "items": record({
        "id": INT, "r": VEC3, "rdot": VEC3, "theta": VEC3, "theta_dot": VEC3, "quat": VEC4,
        "state": {**STRING, "enum": list(STATE_NAMES)},
        "behavior": {**STRING, "enum": list(BEHAVIOR_NAMES)},
        "cop": {**VEC2, "description": "the floor's centre of pressure (x, z), m"},
        "floor_fn": {**NUMBER, "description": "the floor's normal force, N"},
        "foot": {**VEC2, "description": "the stance foot (x, z), m"},
        "contact_points": {**SLOTS3, "description": "contacts, the strongest first, m"},
        "contact_forces": {**SLOTS3, "description": "the normal force on the character at "
                           "each, N (zero: no contact)"}},
        ["id", "r", "rdot", "theta", "theta_dot", "quat", "state", "behavior"])},
}, ["t", "tick", "sim_time", "characters"]), ROWS, _from_rows)


def message(s: CharacterState, tick: int, t: float) -> dict[str, Any]:
    r, v, th, thd, q = (a.tolist() for a in (s.r, s.rdot, s.theta, s.theta_dot, s.quat))
    st, b = s.state.tolist(), s.behavior.tolist()
    return {"t": t, "tick": tick, "sim_time": s.time, "characters": [
        {"id": i, "r": r[i], "rdot": v[i], "theta": th[i], "theta_dot": thd[i], "quat": q[i],
         "state": STATE_NAMES[st[i]], "behavior": BEHAVIOR_NAMES[b[i]]} for i in range(s.n)]}


def rows(s: CharacterState, tick: int, t: float, contacts: Contacts) -> np.ndarray:
    """Every character as a row of :data:`ROWS` (decodes to :func:`message`'s dict, with
    the contacts, ``World.contacts()``)."""
    out = np.empty(s.n, ROWS.dtype)
    out["tick"], out["t"], out["sim_time"], out["id"] = tick, t, s.time, np.arange(s.n)
    out["r"], out["rdot"], out["theta"], out["theta_dot"] = s.r, s.rdot, s.theta, s.theta_dot
    out["quat"], out["state"], out["behavior"] = s.quat, s.state, s.behavior
    c = contacts
    out["cop"], out["floor_fn"], out["foot"] = c.cop, c.normal, c.foot
    out["contact_points"], out["contact_forces"] = c.point, c.force
    return out


def contacts_of(messages: Sequence[dict[str, Any]]) -> Contacts | None:
    """The contacts of every character over the messages, (T, N, ...), or None when the
    recording was made before they were recorded."""
    if not messages or not all(k in messages[0]["characters"][0] for k in CONTACT_FIELDS):
        return None
    cop, fn, foot, points, forces = (column(messages, k, float) for k in CONTACT_FIELDS)
    return Contacts(points, forces, cop, fn, foot)


def column(messages: Sequence[dict[str, Any]], name: str, dtype: Any = None) -> np.ndarray:
    """One field of every character over the messages: (T, N, ...)."""
    return np.array([[c[name] for c in m["characters"]] for m in messages], dtype=dtype)
