"""``/characters/plot``: flat numbers per character that plot at once in Foxglove or
PlotJuggler (``/characters/plot.characters[0].tilt_deg``): position, speed, tilt and the
two lean angles in degrees, heading, the force on it, and its controller state; at
``scene_rate_hz``."""

from __future__ import annotations

from typing import Any

import numpy as np

from interact.channels.base import INT, NUMBER, STRING, Channel, T, record, schema
from sim.state import STATE_NAMES, CharacterState, tilt_angle

FIELDS = {"x": "m", "y": "m", "z": "m", "speed": "m/s", "tilt_deg": "deg",
          "theta_x_deg": "deg", "theta_z_deg": "deg", "heading_deg": "deg", "force": "N"}
CHANNEL = Channel("/characters/plot", schema("interact.CharacterPlot", {
    "t": T, "sim_time": NUMBER,
    "characters": {"type": "array", "items": record({
        "id": INT, "state": STRING,
        **{k: {**NUMBER, "description": unit} for k, unit in FIELDS.items()}})},
}, ["t", "sim_time", "characters"]))


def message(s: CharacterState, t: float, force: np.ndarray) -> dict[str, Any]:
    deg = np.degrees
    tilt = deg(tilt_angle(s.rot)).tolist()
    speed = np.linalg.norm(s.rdot[:, [0, 2]], axis=1).tolist()
    th = deg(s.theta).tolist()
    f = np.linalg.norm(np.asarray(force, float).reshape(-1, 3), axis=1).tolist()
    r, st = s.r.tolist(), s.state.tolist()
    return {"t": t, "sim_time": s.time, "characters": [
        {"id": i, "state": STATE_NAMES[st[i]], "x": r[i][0], "y": r[i][1], "z": r[i][2],
         "speed": speed[i], "tilt_deg": tilt[i], "theta_x_deg": th[i][0],
         "theta_z_deg": th[i][2], "heading_deg": th[i][1], "force": f[i]}
        for i in range(s.n)]}
