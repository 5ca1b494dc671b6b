"""``/foxglove/scene``: ``foxglove.SceneUpdate`` - what Foxglove's 3D panel draws: the floor,
each character's physics body (the ellipsoid trunk and the capsule of feet MuJoCo simulates,
locked to its frame ``character_<id>``), the force arrows acting now and the haptic proxies;
at ``scene_rate_hz``. Every update repeats every entity, so a viewer seeking in a recording
always has the whole scene."""

from __future__ import annotations

from typing import Any

import numpy as np

from interact.channels import transforms
from interact.channels import wellknown as fg
from interact.channels.base import NUMBER, Channel, record
from sim.body import BodyShape

SPHERE = record({"pose": fg.POSE, "size": fg.VECTOR3, "color": fg.COLOR})
CUBE = SPHERE
CYLINDER = record({"pose": fg.POSE, "size": fg.VECTOR3, "bottom_scale": NUMBER,
                   "top_scale": NUMBER, "color": fg.COLOR})
ARROW = record({"pose": fg.POSE, "shaft_length": NUMBER, "shaft_diameter": NUMBER,
                "head_length": NUMBER, "head_diameter": NUMBER, "color": fg.COLOR})
ENTITY = record({
    "timestamp": fg.TIME, "frame_id": fg.FRAME_ID, "id": {"type": "string"},
    "lifetime": fg.DURATION, "frame_locked": {"type": "boolean"},
    "spheres": {"type": "array", "items": SPHERE}, "cubes": {"type": "array", "items": CUBE},
    "cylinders": {"type": "array", "items": CYLINDER},
    "arrows": {"type": "array", "items": ARROW}},
    required=["timestamp", "frame_id", "id", "lifetime", "frame_locked"])
CHANNEL = Channel("/foxglove/scene", {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "foxglove.SceneUpdate",
    **record({"entities": {"type": "array", "items": ENTITY}})})

BODY_COLOR = (0.85, 0.45, 0.25, 0.8)
FLOOR_COLOR = (0.6, 0.6, 0.58, 1.0)
FORCE_COLOR = (0.62, 1.0, 0.05, 1.0)  # the renderer's arrow colour (render.snapshot)
PROXY_COLOR = (0.35, 0.85, 0.95, 1.0)
FLOOR_HALF = 10.0  # m
ARROW_M_PER_N = 1.0 / 1000.0
ARROW_MIN = 0.3  # m
# Foxglove's cylinder runs along its z axis; the feet capsule along the body's x
Z_TO_X = {"x": 0.0, "y": float(np.sqrt(0.5)), "z": 0.0, "w": float(np.sqrt(0.5))}
IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def _entity(entity_id: str, frame: str, ts: dict[str, int], locked: bool = False,
            **primitives: list[dict[str, Any]]) -> dict[str, Any]:
    return {"timestamp": ts, "frame_id": frame, "id": entity_id,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": locked, **primitives}


def _body(shape: BodyShape, character_id: int, ts: dict[str, int]) -> dict[str, Any]:
    col = fg.color(BODY_COLOR, BODY_COLOR[3])
    r, half = shape.feet_radius, shape.feet_half_length
    cx, cy, cz = shape.feet_center
    caps = [{"pose": {"position": fg.vec3((cx + s * half, cy, cz)), "orientation": IDENTITY},
             "size": fg.vec3((2 * r, 2 * r, 2 * r)), "color": col} for s in (-1, 1)]
    trunk = {"pose": {"position": fg.vec3(shape.trunk_center), "orientation": IDENTITY},
             "size": fg.vec3([2 * h for h in shape.trunk_half]), "color": col}
    feet = {"pose": {"position": fg.vec3(shape.feet_center), "orientation": Z_TO_X},
            "size": fg.vec3((2 * r, 2 * r, 2 * half)), "bottom_scale": 1.0, "top_scale": 1.0,
            "color": col}
    return _entity(f"body_{character_id}", transforms.frame_of(character_id), ts, True,
                   spheres=[trunk, *caps], cylinders=[feet])


def bodies(shape: BodyShape, ids: list[int]) -> list[dict[str, Any]]:
    """The characters' body entities (their frames move them; the shapes never change)."""
    return [_body(shape, i, fg.stamp(0)) for i in ids]


def _arrows(force: np.ndarray, point: np.ndarray) -> list[dict[str, Any]]:
    out = []
    for f, p in zip(np.asarray(force, float).reshape(-1, 3),
                    np.asarray(point, float).reshape(-1, 3), strict=True):
        mag = float(np.linalg.norm(f))
        if mag <= 1e-6:
            continue
        d = f / mag
        length = max(mag * ARROW_M_PER_N, ARROW_MIN)
        out.append({"pose": {"position": fg.vec3(p - d * length),
                             "orientation": fg.rotation_from_x(d)},
                    "shaft_length": 0.8 * length, "shaft_diameter": 0.03,
                    "head_length": 0.2 * length, "head_diameter": 0.07,
                    "color": fg.color(FORCE_COLOR)})
    return out


def message(shape: BodyShape, stamp_ns: int, ids: list[int], force: np.ndarray,
            point: np.ndarray, proxies: np.ndarray | None = None,
            proxy_radius: float = 0.03, bodies: list[dict[str, Any]] | None = None
            ) -> dict[str, Any]:
    """The whole scene now: ``force``/``point`` (N, 3) on each character, world frame;
    ``proxies`` (K, 3) or None. ``bodies`` (from :func:`bodies`) saves rebuilding the body
    entities, which only their timestamps change."""
    ts = fg.stamp(stamp_ns)
    floor = {"pose": {"position": fg.vec3((0.0, -0.005, 0.0)), "orientation": IDENTITY},
             "size": fg.vec3((2 * FLOOR_HALF, 0.01, 2 * FLOOR_HALF)),
             "color": fg.color(FLOOR_COLOR)}
    entities = [_entity("floor", fg.WORLD_FRAME, ts, cubes=[floor])]
    if bodies is None:
        bodies = [_body(shape, i, ts) for i in ids]
    entities += [{**b, "timestamp": ts} for b in bodies]
    entities.append(_entity("forces", fg.WORLD_FRAME, ts, arrows=_arrows(force, point)))
    spheres = [] if proxies is None else [
        {"pose": {"position": fg.vec3(p), "orientation": IDENTITY},
         "size": fg.vec3((2 * proxy_radius,) * 3), "color": fg.color(PROXY_COLOR)}
        for p in np.asarray(proxies, float).reshape(-1, 3)]
    entities.append(_entity("proxies", fg.WORLD_FRAME, ts, spheres=spheres))
    return {"entities": entities}
