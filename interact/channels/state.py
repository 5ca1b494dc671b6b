"""``/characters/state``: R = (r, θ, ṙ, θ̇), orientation, controller state and behaviour of
every character, at ``state_rate_hz``."""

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
from sim.state import BEHAVIOR_NAMES, STATE_NAMES, CharacterState

ROWS = Rows([("tick", "i8", ()), ("t", "f8", ()), ("sim_time", "f8", ()), ("id", "i4", ()),
             ("r", "f8", (3,)), ("rdot", "f8", (3,)), ("theta", "f8", (3,)),
             ("theta_dot", "f8", (3,)), ("quat", "f8", (4,)), ("state", "u1", ()),
             ("behavior", "u1", ())])


def _from_rows(arr: np.ndarray, side: list[Any]) -> list[dict[str, Any]]:
    """One message per tick, its characters in order."""
    out: list[dict[str, Any]] = []
    cols = {k: arr[k].tolist() for k in arr.dtype.names}
    for j in range(len(arr)):
        tick = cols["tick"][j]
        if not out or out[-1]["tick"] != tick:
            out.append({"t": cols["t"][j], "tick": tick, "sim_time": cols["sim_time"][j],
                        "characters": []})
        out[-1]["characters"].append({
            "id": cols["id"][j], "r": cols["r"][j], "rdot": cols["rdot"][j],
            "theta": cols["theta"][j], "theta_dot": cols["theta_dot"][j],
            "quat": cols["quat"][j], "state": STATE_NAMES[cols["state"][j]],
            "behavior": BEHAVIOR_NAMES[cols["behavior"][j]]})
    return out


CHANNEL = Channel("/characters/state", schema("interact.CharacterStates", {
    "t": T, "tick": TICK, "sim_time": NUMBER,
    "characters": {"type": "array", "items": record({
        "id": INT, "r": VEC3, "rdot": VEC3, "theta": VEC3, "theta_dot": VEC3, "quat": VEC4,
        "state": {**STRING, "enum": list(STATE_NAMES)},
        "behavior": {**STRING, "enum": list(BEHAVIOR_NAMES)}})},
}, ["t", "tick", "sim_time", "characters"]), ROWS, _from_rows)


def message(s: CharacterState, tick: int, t: float) -> dict[str, Any]:
    r, v, th, thd, q = (a.tolist() for a in (s.r, s.rdot, s.theta, s.theta_dot, s.quat))
    st, b = s.state.tolist(), s.behavior.tolist()
    return {"t": t, "tick": tick, "sim_time": s.time, "characters": [
        {"id": i, "r": r[i], "rdot": v[i], "theta": th[i], "theta_dot": thd[i], "quat": q[i],
         "state": STATE_NAMES[st[i]], "behavior": BEHAVIOR_NAMES[b[i]]} for i in range(s.n)]}


def rows(s: CharacterState, tick: int, t: float) -> np.ndarray:
    """Every character as a row of :data:`ROWS` (decodes to :func:`message`'s dict)."""
    out = np.empty(s.n, ROWS.dtype)
    out["tick"], out["t"], out["sim_time"], out["id"] = tick, t, s.time, np.arange(s.n)
    out["r"], out["rdot"], out["theta"], out["theta_dot"] = s.r, s.rdot, s.theta, s.theta_dot
    out["quat"], out["state"], out["behavior"] = s.quat, s.state, s.behavior
    return out


def column(messages: Sequence[dict[str, Any]], name: str, dtype: Any = None) -> np.ndarray:
    """One field of every character over the messages: (T, N, ...)."""
    return np.array([[c[name] for c in m["characters"]] for m in messages], dtype=dtype)
