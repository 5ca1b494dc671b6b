"""``/characters/state``: R = (r, θ, ṙ, θ̇), orientation, controller state and behaviour of
every character, at ``state_rate_hz``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from interact.channels.base import INT, NUMBER, STRING, TICK, VEC3, VEC4, Channel, T, record, schema
from sim.state import BEHAVIOR_NAMES, STATE_NAMES, CharacterState

CHANNEL = Channel("/characters/state", schema("interact.CharacterStates", {
    "t": T, "tick": TICK, "sim_time": NUMBER,
    "characters": {"type": "array", "items": record({
        "id": INT, "r": VEC3, "rdot": VEC3, "theta": VEC3, "theta_dot": VEC3, "quat": VEC4,
        "state": {**STRING, "enum": list(STATE_NAMES)},
        "behavior": {**STRING, "enum": list(BEHAVIOR_NAMES)}})},
}, ["t", "tick", "sim_time", "characters"]))


def message(s: CharacterState, tick: int, t: float) -> dict[str, Any]:
    r, v, th, thd, q = (a.tolist() for a in (s.r, s.rdot, s.theta, s.theta_dot, s.quat))
    st, b = s.state.tolist(), s.behavior.tolist()
    return {"t": t, "tick": tick, "sim_time": s.time, "characters": [
        {"id": i, "r": r[i], "rdot": v[i], "theta": th[i], "theta_dot": thd[i], "quat": q[i],
         "state": STATE_NAMES[st[i]], "behavior": BEHAVIOR_NAMES[b[i]]} for i in range(s.n)]}


def column(messages: Sequence[dict[str, Any]], name: str, dtype: Any = None) -> np.ndarray:
    """One field of every character over the messages: (T, N, ...)."""
    return np.array([[c[name] for c in m["characters"]] for m in messages], dtype=dtype)
