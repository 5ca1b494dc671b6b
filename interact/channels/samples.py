"""``/devices/<i>/samples``: every decoded sample of device i, as the loop consumed it.

Both timestamps (``t_arrival_ns`` on the loop's clock since the session started, the
device's own ``t_device``), the tick that consumed it (what replay keys on), validity, the
vectors of its kind, buttons, and the driver's extras. Recorded as binary rows
(:func:`row`, every vector of every kind in one layout, the extras in the batch's side list);
:func:`message` is the same sample as one JSON message (what a row decodes to), and
:func:`sample` rebuilds the :class:`devices.samples.Sample` the loop saw.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from common.errors import UserError
from devices.samples import ForceSample, HandleSample, PoseSample, Sample
from interact.channels.base import (
    INT,
    STRING,
    VEC3,
    VEC4,
    Channel,
    Rows,
    jsonable,
    nan_none,
    schema,
)

KINDS: dict[str, type[Sample]] = {"force": ForceSample, "pose": PoseSample,
                                  "handle": HandleSample}

KIND_NAMES = list(KINDS)
VECTORS = {"force": 3, "torque": 3, "position": 3, "orientation": 4, "velocity": 3,
           "angular_velocity": 3, "force_command": 3}
NO_BUTTONS = -1
ROWS = Rows([("t_arrival_ns", "i8", ()), ("t_device", "f8", ()), ("tick", "i8", ()),
             ("t_loop", "f8", ()), ("seq", "i8", ()), ("valid", "u1", ()), ("kind", "u1", ()),
             ("buttons", "i8", ()), ("extras", "i4", ())]
            + [(k, "f8", (n,)) for k, n in VECTORS.items()])
_ABSENT = {k: [0.0] * n for k, n in VECTORS.items()}
_ABSENT["orientation"] = [1.0, 0.0, 0.0, 0.0]
_KIND_CODE = {k: i for i, k in enumerate(KIND_NAMES)}


def _from_rows(arr: np.ndarray, side: list[Any]) -> list[dict[str, Any]]:
    out = []
    cols = {k: arr[k].tolist() for k in arr.dtype.names}
    for j in range(len(arr)):
        kind = KIND_NAMES[cols["kind"][j]]
        rel = cols["t_arrival_ns"][j]
        d: dict[str, Any] = {"t": rel * 1e-9, "t_arrival_ns": rel,
                             "t_device": nan_none(cols["t_device"][j]), "tick": cols["tick"][j],
                             "t_loop": cols["t_loop"][j], "seq": cols["seq"][j],
                             "valid": bool(cols["valid"][j]), "kind": kind}
        for k in KINDS[kind].VECTORS:
            d[k] = cols[k][j]
        if cols["buttons"][j] != NO_BUTTONS:
            d["buttons"] = cols["buttons"][j]
        if cols["extras"][j] >= 0:
            d["extras"] = side[cols["extras"][j]]
        out.append(d)
    return out


CHANNEL = Channel("/devices/{i}/samples", schema("interact.DeviceSample", {
    "t": {"type": "number", "description": "arrival, seconds since the session started"},
    "t_arrival_ns": {"type": "integer", "description": "arrival on the loop clock, ns since "
                                                       "the session started"},
    "t_device": {"type": ["number", "null"], "description": "the device's own timestamp (s)"},
    "tick": {"type": "integer", "description": "the loop tick that consumed it"},
    "t_loop": {"type": "number", "description": "time of the consuming tick"},
    "seq": INT, "valid": {"type": "boolean"},
    "kind": {**STRING, "enum": list(KINDS)},
    "force": VEC3, "torque": VEC3, "position": VEC3, "orientation": VEC4,
    "velocity": VEC3, "angular_velocity": VEC3, "force_command": VEC3,
    "buttons": INT,
    "extras": {"type": "object", "description": "driver extras: status, invalid reason, raw "
                                                "values, routing hints (character, point_body)"},
}, ["t", "t_arrival_ns", "tick", "valid", "kind"]), ROWS, _from_rows)

_PLAIN = (int, float, str, bool, type(None))


def message(s: Sample, tick: int | None, t_loop: float | None = None,
            t0_ns: int = 0) -> dict[str, Any]:
    """A sample as recorded: arrival relative to the session start ``t0_ns``. Without a
    ``tick`` (``interact devices read``) the loop's fields are left out."""
    rel = s.t_arrival_ns - t0_ns
    d: dict[str, Any] = {"t": rel * 1e-9, "t_arrival_ns": rel, "t_device": s.t_device}
    if tick is not None:
        d["tick"] = tick
        d["t_loop"] = t_loop
    d.update(seq=s.seq, valid=s.valid, kind=s.kind)
    for k in s.VECTORS:
        d[k] = getattr(s, k).tolist()  # finite: invalid samples carry zeros
    if hasattr(s, "buttons"):
        d["buttons"] = s.buttons
    if s.extras:
        d["extras"] = extras(s)
    return d


def extras(s: Sample) -> dict[str, Any]:
    """The sample's extras as JSON values."""
    ex = s.extras
    flat = all(type(v) in _PLAIN for v in ex.values()) and all(
        math.isfinite(v) for v in ex.values() if type(v) is float)
    return ex if flat else jsonable(ex)


def row(s: Sample, tick: int, t_loop: float, t0_ns: int, extras_index: int) -> tuple:
    """The sample as a flat row of :data:`ROWS` (``extras_index``: its extras in the batch's
    side list, -1 for none); decodes to :func:`message`'s dict."""
    td = s.t_device
    out = [s.t_arrival_ns - t0_ns, math.nan if td is None else td, tick, t_loop, s.seq,
           s.valid, _KIND_CODE[s.kind], getattr(s, "buttons", NO_BUTTONS), extras_index]
    mine = s.VECTORS
    for k in VECTORS:
        out += getattr(s, k).tolist() if k in mine else _ABSENT[k]
    return tuple(out)


def sample(d: dict[str, Any]) -> Sample:
    """Rebuild a recorded sample as the recorded session's loop saw it."""
    kind = d.get("kind", "force")
    cls = KINDS.get(kind)
    if cls is None:
        raise UserError(f"recorded sample of unknown kind {kind!r}")
    kw: dict[str, Any] = {k: np.asarray(d[k], float) for k in cls.VECTORS if k in d}
    if "buttons" in d and kind != "force":
        kw["buttons"] = int(d["buttons"])
    return cls(t_arrival_ns=int(d["t_arrival_ns"]), valid=bool(d["valid"]),
               t_device=d.get("t_device"), seq=int(d.get("seq", 0)),
               extras=dict(d.get("extras") or {}), **kw)
