"""``/foxglove/transforms``: ``foxglove.FrameTransforms`` - each character's rigid body S_r as
a frame ``character_<id>`` in ``world``, and ``world`` in Foxglove's z-up ``map``; at
``scene_rate_hz``."""

from __future__ import annotations

from typing import Any

from interact.channels import wellknown as fg
from interact.channels.base import Channel, record
from sim.state import CharacterState

TRANSFORM = record({"timestamp": fg.TIME, "parent_frame_id": fg.FRAME_ID,
                    "child_frame_id": fg.FRAME_ID, "translation": fg.VECTOR3,
                    "rotation": fg.QUATERNION})
CHANNEL = Channel("/foxglove/transforms", {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "foxglove.FrameTransforms",
    **record({"transforms": {"type": "array", "items": TRANSFORM}})})


def frame_of(character_id: int) -> str:
    return f"character_{character_id}"


def message(s: CharacterState, stamp_ns: int, ids: list[int] | None = None) -> dict[str, Any]:
    ts = fg.stamp(stamp_ns)
    ids = list(range(s.n)) if ids is None else ids
    out = [{"timestamp": ts, "parent_frame_id": fg.ROOT_FRAME, "child_frame_id": fg.WORLD_FRAME,
            "translation": fg.vec3((0, 0, 0)), "rotation": fg.quat_xyzw(fg.WORLD_IN_MAP)}]
    r, q = s.r.tolist(), s.quat.tolist()
    out += [{"timestamp": ts, "parent_frame_id": fg.WORLD_FRAME, "child_frame_id": frame_of(i),
             "translation": fg.vec3(r[k]), "rotation": fg.quat_wxyz(q[k])}
            for k, i in enumerate(ids)]
    return {"transforms": out}
