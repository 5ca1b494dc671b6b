"""``/forces/feedback``: the force commanded to each handle, every tick while it is coupled
and the zero that follows a release or a pause, with its proxy's position."""

from __future__ import annotations

from typing import Any

from interact.channels.base import INT, TICK, VEC3, Channel, T, schema

CHANNEL = Channel("/forces/feedback", schema("interact.FeedbackForce", {
    "t": T, "tick": TICK, "device": INT,
    "force": {**VEC3, "description": "N, in the device's mount target frame"},
    "proxy": {**VEC3, "description": "the proxy's world position (m)"},
    "coupled": {"type": "boolean", "description": "the coupling was active this tick"},
}, ["t", "tick", "device", "force", "proxy", "coupled"]))


def message(tick: int, t: float, device: int, force: list[float], proxy: list[float],
            coupled: bool) -> dict[str, Any]:
    return {"t": t, "tick": tick, "device": device, "force": force, "proxy": proxy,
            "coupled": coupled}
