"""``/devices/<i>/samples``: every decoded sample of device i, as the loop consumed it.

Both timestamps (``t_arrival_ns`` on the loop's clock since the session started, the
device's own ``t_device``), the tick that consumed it (what replay keys on), validity, the
vectors of its kind, buttons, and the driver's extras. :func:`message` writes one,
:func:`sample` rebuilds the :class:`devices.samples.Sample` the loop saw.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from common.errors import UserError
from devices.samples import ForceSample, HandleSample, PoseSample, Sample
from interact.channels.base import INT, STRING, VEC3, VEC4, Channel, jsonable, schema

KINDS: dict[str, type[Sample]] = {"force": ForceSample, "pose": PoseSample,
                                  "handle": HandleSample}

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
}, ["t", "t_arrival_ns", "tick", "valid", "kind"]))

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
        ex = s.extras
        flat = all(type(v) in _PLAIN for v in ex.values()) and all(
            math.isfinite(v) for v in ex.values() if type(v) is float)
        d["extras"] = ex if flat else jsonable(ex)
    return d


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
