"""``/forces/feedback``: the force commanded to each handle, every tick while it is coupled
and the zero that follows a release or a pause, with its proxy's position."""

from __future__ import annotations

from typing import Any

import numpy as np

from interact.channels.base import INT, TICK, VEC3, Channel, Rows, T, schema

ROWS = Rows([("tick", "i8", ()), ("t", "f8", ()), ("device", "i4", ()), ("force", "f8", (3,)),
             ("proxy", "f8", (3,)), ("coupled", "u1", ())])


def _from_rows(arr: np.ndarray, side: list[Any]) -> list[dict[str, Any]]:
    cols = {k: arr[k].tolist() for k in arr.dtype.names}
    return [{"t": cols["t"][j], "tick": cols["tick"][j], "device": cols["device"][j],
             "force": cols["force"][j], "proxy": cols["proxy"][j],
             "coupled": bool(cols["coupled"][j])} for j in range(len(arr))]


CHANNEL = Channel("/forces/feedback", schema("interact.FeedbackForce", {
    "t": T, "tick": TICK, "device": INT,
    "force": {**VEC3, "description": "N, in the device's mount target frame"},
    "proxy": {**VEC3, "description": "the proxy's world position (m)"},
    "coupled": {"type": "boolean", "description": "the coupling was active this tick"},
}, ["t", "tick", "device", "force", "proxy", "coupled"]), ROWS, _from_rows)


def row(tick: int, t: float, device: int, force: list[float], proxy: list[float],
        coupled: bool) -> tuple:
    """The command as a flat row of :data:`ROWS` (decodes to one message of the schema)."""
    return (tick, t, device, *force, *proxy, coupled)
