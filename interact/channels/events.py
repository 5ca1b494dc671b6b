"""``/session/events``: started, connected, disconnected, reconnected (with ``gap_s``), error,
overrun, command (pause, resume, reset, arming commands, speed), stopped."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from interact.channels.base import INT, NUMBER, STRING, TICK, Channel, T, schema

KINDS = ("started", "connected", "disconnected", "reconnected", "error", "overrun", "command",
         "stopped")
DEVICE_KINDS = ("disconnected", "reconnected", "error")  # what a replayed device re-emits

CHANNEL = Channel("/session/events", schema("interact.SessionEvent", {
    "t": T, "tick": TICK, "kind": {**STRING, "enum": list(KINDS)},
    "device": {"type": ["integer", "null"]}, "message": STRING,
    "gap_s": {**NUMBER, "description": "reconnected: how long the device was away (s)"},
    "t_event": {**NUMBER, "description": "when the device layer saw it (s since the start)"},
    "t0_perf_ns": {**INT, "description": "started: perf_counter_ns of tick 0 (wall clock)"},
    "scheduling": {**STRING, "description": "started: the loop's scheduling"},
    "ticks": {**INT, "description": "stopped: ticks run"},
    "steps": {**INT, "description": "stopped: world steps"},
}, ["t", "tick", "kind", "device", "message"]))


def message(t: float, tick: int, kind: str, device: int | None, text: str = "",
            **extra: Any) -> dict[str, Any]:
    return {"t": t, "tick": tick, "kind": kind, "device": device, "message": text, **extra}


def commands(messages: Sequence[dict[str, Any]]) -> list[tuple[int, str]]:
    """(tick, command) of every recorded command, for a replay to give at the same ticks."""
    return [(int(e["tick"]), e["message"]) for e in messages if e["kind"] == "command"]


def of_device(messages: Sequence[dict[str, Any]], device: int,
              kinds: Sequence[str] = DEVICE_KINDS) -> list[dict[str, Any]]:
    return [e for e in messages if e.get("device") == device and e["kind"] in kinds]
