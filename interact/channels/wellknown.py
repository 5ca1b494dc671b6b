"""Pieces of Foxglove's well-known message schemas (``foxglove.*``), as JSON Schema, for the
channels that let Foxglove draw a session in 3D and plot it (``transforms``, ``scene``).

Foxglove picks its panels by the schema name (``foxglove.FrameTransforms``,
``foxglove.SceneUpdate``); the messages are JSON (Foxglove reads JSON-encoded messages with a
``jsonschema`` schema). These schemas are the subset of Foxglove's published ones that the
channels write, with the same field names and types (tests/interact/test_foxglove.py builds
every message again with foxglove-sdk's own types, which refuse any other field).

Frames: the world is y up (as everywhere in this project); Foxglove's views are z up, so
the transforms also give ``map`` (z up) -> ``world`` (a quarter turn about x).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from interact.channels.base import NUMBER, STRING, record

TIME = record({"sec": {"type": "integer", "minimum": 0},
               "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})
DURATION = record({"sec": {"type": "integer"},
                   "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})
VECTOR3 = record({"x": NUMBER, "y": NUMBER, "z": NUMBER})
QUATERNION = record({"x": NUMBER, "y": NUMBER, "z": NUMBER, "w": NUMBER})
COLOR = record({"r": NUMBER, "g": NUMBER, "b": NUMBER, "a": NUMBER})
POSE = record({"position": VECTOR3, "orientation": QUATERNION})
FRAME_ID = STRING

ROOT_FRAME = "map"  # Foxglove's z-up fixed frame
WORLD_FRAME = "world"  # this project's y-up world
# map -> world: +90 degrees about x takes the world's y (up) to the map's z (up)
WORLD_IN_MAP = (math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))  # x, y, z, w


def stamp(t_ns: int) -> dict[str, int]:
    return {"sec": int(t_ns // 1_000_000_000), "nsec": int(t_ns % 1_000_000_000)}


def vec3(v: Any) -> dict[str, float]:
    x, y, z = (float(c) for c in v)
    return {"x": x, "y": y, "z": z}


def quat_wxyz(q: Any) -> dict[str, float]:
    """This project's (w, x, y, z) as Foxglove's {x, y, z, w}."""
    w, x, y, z = (float(c) for c in q)
    return {"x": x, "y": y, "z": z, "w": w}


def quat_xyzw(q: tuple[float, float, float, float]) -> dict[str, float]:
    x, y, z, w = q
    return {"x": x, "y": y, "z": z, "w": w}


def color(rgb: Any, a: float = 1.0) -> dict[str, float]:
    r, g, b = (float(c) for c in rgb[:3])
    return {"r": r, "g": g, "b": b, "a": float(a)}


def rotation_from_x(d: np.ndarray) -> dict[str, float]:
    """The quaternion turning +x onto the unit vector ``d`` (Foxglove arrows point along +x)."""
    x = np.array([1.0, 0.0, 0.0])
    c = float(np.dot(x, d))
    if c < -0.999999:
        return {"x": 0.0, "y": 0.0, "z": 1.0, "w": 0.0}  # half a turn about z
    axis = np.cross(x, d)
    w = 1.0 + c
    n = math.sqrt(w * w + float(axis @ axis))
    return {"x": axis[0] / n, "y": axis[1] / n, "z": axis[2] / n, "w": w / n}
