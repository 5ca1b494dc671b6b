"""Foxglove: a recording's Foxglove channels (FrameTransforms, SceneUpdate, the plot
channel) validate against their schemas and are what foxglove-sdk's own types accept; the
live server, on loopback, streams transforms that match the session's state."""

from __future__ import annotations

import json
import struct
import threading
import time

import numpy as np
import pytest

from common.errors import UserError
from interact.foxglove import parse_address
from interact.recorder import read_recording
from interact.session import Session, run_session
from interact.session_config import DeviceEntry, SessionOptions
from tests.interact.channel_checks import schemas_in_file, validate_recording

TRANSFORMS, SCENE, PLOT, STATE = ("/foxglove/transforms", "/foxglove/scene",
                                  "/characters/plot", "/characters/state")


def _opts(cfg, **kw) -> SessionOptions:
    return SessionOptions(sim=cfg, n_characters=2, clock="sim", speed=None, duration=2.0,
                          devices=[DeviceEntry("mock://random-impacts?seed=2")], **kw)


def _rebuild(fg, value, cls):
    """``value`` (our JSON) as the foxglove-sdk message type ``cls``: the SDK takes exactly
    its schema's fields (a wrong name or type raises)."""
    m = fg.messages

    def vec(d):
        return m.Vector3(**d)

    def quat(d):
        return m.Quaternion(**d)

    def pose(d):
        return m.Pose(position=vec(d["position"]), orientation=quat(d["orientation"]))

    def color(d):
        return m.Color(**d)

    def ts(d):
        return m.Timestamp(**d)

    if cls == "FrameTransforms":
        return m.FrameTransforms(transforms=[m.FrameTransform(
            timestamp=ts(t["timestamp"]), parent_frame_id=t["parent_frame_id"],
            child_frame_id=t["child_frame_id"], translation=vec(t["translation"]),
            rotation=quat(t["rotation"])) for t in value["transforms"]])
    entities = []
    for e in value["entities"]:
        entities.append(m.SceneEntity(
            timestamp=ts(e["timestamp"]), frame_id=e["frame_id"], id=e["id"],
            lifetime=m.Duration(**e["lifetime"]), frame_locked=e["frame_locked"],
            spheres=[m.SpherePrimitive(pose=pose(s["pose"]), size=vec(s["size"]),
                                       color=color(s["color"])) for s in e.get("spheres", [])],
            cubes=[m.CubePrimitive(pose=pose(s["pose"]), size=vec(s["size"]),
                                   color=color(s["color"])) for s in e.get("cubes", [])],
            cylinders=[m.CylinderPrimitive(pose=pose(s["pose"]), size=vec(s["size"]),
                                           bottom_scale=s["bottom_scale"],
                                           top_scale=s["top_scale"], color=color(s["color"]))
                       for s in e.get("cylinders", [])],
            arrows=[m.ArrowPrimitive(pose=pose(a["pose"]), shaft_length=a["shaft_length"],
                                     shaft_diameter=a["shaft_diameter"],
                                     head_length=a["head_length"],
                                     head_diameter=a["head_diameter"], color=color(a["color"]))
                    for a in e.get("arrows", [])]))
    return m.SceneUpdate(entities=entities)


def test_a_recording_carries_foxglove_channels_in_their_schemas(tmp_path, cfg):
    fg = pytest.importorskip("foxglove")
    path = tmp_path / "s.mcap"
    result = run_session(_opts(cfg, record=str(path)))
    assert result.error is None
    counts = validate_recording(path)  # every message against the schema the file carries
    assert counts[TRANSFORMS] == counts[SCENE] == counts[PLOT] == 60  # 30 Hz for 2 s
    schemas = schemas_in_file(path)
    assert schemas[TRANSFORMS]["title"] == "foxglove.FrameTransforms"
    assert schemas[SCENE]["title"] == "foxglove.SceneUpdate"
    rec = read_recording(path)
    transforms, scenes = rec.topic(TRANSFORMS), rec.topic(SCENE)
    for msg in transforms[::10]:
        assert _rebuild(fg, msg, "FrameTransforms").encode()
    for msg in scenes[::10]:
        assert _rebuild(fg, msg, "SceneUpdate").encode()
    # the frames are the characters' rigid bodies: as /characters/state at the same moment
    states = {m["sim_time"]: m for m in rec.topic(STATE)}
    plots = rec.topic(PLOT)
    for tf, plot in zip(transforms, plots, strict=True):
        state = states.get(plot["sim_time"])
        if state is None:
            continue
        for c, t in zip(state["characters"], tf["transforms"][1:], strict=True):
            assert t["child_frame_id"] == f"character_{c['id']}"
            got = [t["translation"][k] for k in "xyz"]
            assert got == pytest.approx(c["r"], abs=1e-12)
    # the pushes show as arrows while they act
    arrows = [len(e["arrows"]) for s in scenes for e in s["entities"] if e["id"] == "forces"]
    assert max(arrows) >= 1 and min(arrows) == 0


def test_the_address_is_loopback_unless_asked():
    assert parse_address("127.0.0.1:8765") == ("127.0.0.1", 8765)
    assert parse_address(":9000") == ("127.0.0.1", 9000)
    assert parse_address("0.0.0.0:8765") == ("0.0.0.0", 8765)  # only when asked
    with pytest.raises(UserError, match="give HOST:PORT"):
        parse_address("localhost:http")


def test_a_loopback_client_receives_transforms_matching_the_state(cfg):
    pytest.importorskip("foxglove")
    sync = pytest.importorskip("websockets.sync.client")
    opts = SessionOptions(sim=cfg, n_characters=1, clock="sim", speed=1.0, duration=2.5,
                          devices=[DeviceEntry("mock://random-impacts?seed=2")],
                          foxglove="127.0.0.1:0")
    session = Session(opts)
    done: dict = {}
    runner = threading.Thread(target=lambda: done.update(result=session.run()), daemon=True)
    runner.start()
    deadline = time.monotonic() + 20
    while session.foxglove is None and time.monotonic() < deadline:
        time.sleep(0.01)
    server = session.foxglove
    assert server is not None and server.host == "127.0.0.1"
    pairs = []
    with sync.connect(server.url, subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
        channels: dict[str, int] = {}
        while len(channels) < 4:
            msg = json.loads(ws.recv(timeout=10))
            if msg["op"] == "advertise":
                channels.update({c["topic"]: c["id"] for c in msg["channels"]})
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": 1, "channelId": channels[TRANSFORMS]},
            {"id": 2, "channelId": channels[STATE]}]}))
        last_tf = None
        while len(pairs) < 10:
            data = ws.recv(timeout=10)
            if isinstance(data, str):
                continue
            op, sub, _ = struct.unpack_from("<BIQ", data)
            body = json.loads(data[13:])
            if sub == 1:
                last_tf = body
            elif sub == 2 and last_tf is not None:  # published right after its transforms
                pairs.append((last_tf, body))
                last_tf = None
    runner.join(30)
    assert done["result"].error is None and server.sent >= 10
    for tf, state in pairs:
        r = state["characters"][0]["r"]
        t = tf["transforms"][1]
        assert t["child_frame_id"] == "character_0"
        assert [t["translation"][k] for k in "xyz"] == pytest.approx(r, abs=1e-12)
    assert np.ptp([p[1]["sim_time"] for p in pairs]) > 0  # it streamed as the session ran
