"""``/session/loop``: once a second, the loop's rate, period and lateness percentiles, overrun
counters, and each device's counters."""

from __future__ import annotations

from typing import Any

from interact.channels.base import INT, NUMBER, STRING, TICK, Channel, T, record, schema

_PERCENTILES = record({"p50": NUMBER, "p99": NUMBER, "max": NUMBER})

CHANNEL = Channel("/session/loop", schema("interact.LoopStatus", {
    "ticks": {**INT, "description": "ticks run so far"},
    "rate_hz": NUMBER,
    "period_us": _PERCENTILES, "lateness_us": _PERCENTILES,
    "overruns": {**INT, "description": "ticks more than 1 ms late"},
    "dropped": {**INT, "description": "ticks dropped by the overrun policy"},
    "overrun_events": {**INT, "description": "times the policy dropped ticks"},
    "devices": {"type": "array", "items": record({
        "index": INT, "name": STRING, "connected": {"type": "boolean"}, "rate_hz": NUMBER,
        "samples": INT, "invalid": INT, "dropped": INT, "disconnects": INT,
        "reconnects": INT, "not_recorded": INT})},
    "t": T, "tick": TICK, "sim_time": NUMBER,
}, ["ticks", "rate_hz", "period_us", "lateness_us", "overruns", "dropped", "overrun_events",
    "devices", "t", "tick", "sim_time"]))


def message(summary: dict[str, Any], devices: list[dict[str, Any]], t: float, tick: int,
            sim_time: float) -> dict[str, Any]:
    """``summary`` is :meth:`interact.loop.LoopStats.summary`."""
    return {**summary, "devices": devices, "t": t, "tick": tick, "sim_time": sim_time}
