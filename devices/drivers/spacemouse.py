"""3Dconnexion SpaceMouse family over hidapi: ``spacemouse://[SERIAL]``, a rate-controlled pose.

Facts from ../shared/PROTOCOLS.md (spacenavd ``src/dev.c``, PySpaceMouse ``devices.toml``,
AndunHH captures, a real Compact report from CloudCompare PR 2339):

- Interface: usage page 0x01, usage 0x08 (multi-axis controller). A receiver exposes several
  interfaces; the driver picks that one, never simply the first path.
- hidapi returns the report id as byte 0. Split models: report 0x01 = X Y Z, 0x02 = Rx Ry Rz,
  int16 LE each (7 bytes). Combined models (Wireless, Pro Wireless, Enterprise, Universal
  Receiver): one 13-byte report 0x01 with all six. Report 0x03: buttons, an LSB-first
  bitfield from byte 1. Other report ids (battery, ...) are ignored.
- Range about +-350 counts per axis (it can exceed that).

Rate control: the cap's displacement is a velocity, not a position. Per axis
``u = counts / full_scale``, a dead zone ``d`` gives ``u' = sign(u) max(|u| - d, 0) / (1 - d)``
(limited to +-2), and ``velocity = speed * u'`` (m/s), ``angular velocity = rot_speed * u'``
(rad/s). The driver integrates them (zero-order hold between reports) into a position,
kept within +-``limit`` m per axis, and an orientation; while the cap is held off centre
and the device is quiet it keeps integrating. Samples: one per report, plus one every
``idle_ms`` while moving; ``extras`` carry ``axes`` (the six raw counts, HID order X Y Z Rx
Ry Rz, before any mapping), ``velocity`` and ``angular_velocity`` (world-aligned).

Axis mapping. HID axes (as spacenavd reads them): X to the right, Y toward the user, Z down
(pressing the cap gives +Z), a right-handed frame; rotations about those axes. The default
``axes=x,-z,y`` maps them into the world frame of SIM_API (y up) seen by a camera in front of
the character (at +z, looking along -z): world x = HID X (screen right), world y = -HID Z
(lifting the cap moves up), world z = HID Y (pulling the cap toward you moves toward the
camera, pushing it away moves into the screen). Rotations map the same way. Drivers disagree
on signs; change ``axes`` (any signed permutation) or add a ``[mount]`` rotation.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from common import rotations as rot
from devices import hidio
from devices.base import Device, DeviceSpec, Option, UsbId
from devices.errors import DeviceOptionError
from devices.samples import Sample

VID_LOGITECH, VID_3DCONNEXION = 0x046D, 0x256F
USAGE_PAGE, USAGE = 0x01, 0x08
SPLIT, COMBINED = "split", "combined"

# (vendor id, product id) -> (model, report layout). Every 6-DoF model in PROTOCOLS.md.
MODELS: dict[tuple[int, int], tuple[str, str]] = {
    (VID_LOGITECH, 0xC603): ("SpaceMouse Plus (XT)", SPLIT),
    (VID_LOGITECH, 0xC605): ("CadMan", SPLIT),
    (VID_LOGITECH, 0xC606): ("SpaceMouse Classic", SPLIT),
    (VID_LOGITECH, 0xC621): ("SpaceBall 5000", SPLIT),
    (VID_LOGITECH, 0xC623): ("SpaceTraveler", SPLIT),
    (VID_LOGITECH, 0xC625): ("SpacePilot", SPLIT),
    (VID_LOGITECH, 0xC626): ("SpaceNavigator", SPLIT),
    (VID_LOGITECH, 0xC627): ("SpaceExplorer", SPLIT),
    (VID_LOGITECH, 0xC628): ("SpaceNavigator for Notebooks", SPLIT),
    (VID_LOGITECH, 0xC629): ("SpacePilot Pro", SPLIT),
    (VID_LOGITECH, 0xC62B): ("SpaceMouse Pro", SPLIT),
    (VID_3DCONNEXION, 0xC62E): ("SpaceMouse Wireless (cable)", COMBINED),
    (VID_3DCONNEXION, 0xC62F): ("SpaceMouse Wireless (receiver)", COMBINED),
    (VID_3DCONNEXION, 0xC631): ("SpaceMouse Pro Wireless (cable)", COMBINED),
    (VID_3DCONNEXION, 0xC632): ("SpaceMouse Pro Wireless (receiver)", COMBINED),
    (VID_3DCONNEXION, 0xC633): ("SpaceMouse Enterprise", COMBINED),
    (VID_3DCONNEXION, 0xC635): ("SpaceMouse Compact", SPLIT),
    (VID_3DCONNEXION, 0xC636): ("SpaceMouse Module", SPLIT),
    (VID_3DCONNEXION, 0xC638): ("SpaceMouse Pro Wireless Bluetooth Edition", COMBINED),
    (VID_3DCONNEXION, 0xC63A): ("SpaceMouse Wireless Bluetooth Edition", COMBINED),
    (VID_3DCONNEXION, 0xC652): ("3Dconnexion Universal Receiver", COMBINED),
}


def parse_report(report: bytes, layout: str = "auto") -> dict[str, Any]:
    """Decode one input report: ``{"translation": (X, Y, Z)}``, ``{"rotation": (Rx, Ry,
    Rz)}``, both (combined layout), ``{"buttons": mask}``, or ``{}`` for other reports.
    ``layout`` "auto" tells split from combined by the report's length."""
    if not report:
        return {}
    rid = report[0]
    if rid == 0x03:
        return {"buttons": int.from_bytes(report[1:33], "little")}
    if rid == 0x01:
        combined = layout == COMBINED or (layout == "auto" and len(report) >= 13)
        if combined and len(report) >= 13:
            v = np.frombuffer(report, "<i2", 6, 1).tolist()
            return {"translation": tuple(v[:3]), "rotation": tuple(v[3:])}
        if len(report) >= 7:
            return {"translation": tuple(np.frombuffer(report, "<i2", 3, 1).tolist())}
    if rid == 0x02 and len(report) >= 7 and layout != COMBINED:
        return {"rotation": tuple(np.frombuffer(report, "<i2", 3, 1).tolist())}
    return {}


def axis_matrix(text: str, where: str) -> np.ndarray:
    """The 3x3 signed permutation of an ``axes`` option like ``x,-z,y`` (row i = world axis i
    as a HID axis)."""
    parts = [p.strip().lower() for p in text.split(",")]
    m = np.zeros((3, 3))
    ok = len(parts) == 3
    for i, p in enumerate(parts if ok else []):
        sign = -1.0 if p.startswith("-") else 1.0
        name = p.lstrip("+-")
        if name not in ("x", "y", "z"):
            ok = False
            break
        m[i, "xyz".index(name)] = sign
    if not ok or sorted(np.flatnonzero(m) % 3) != [0, 1, 2]:
        raise DeviceOptionError(f"{where}: option axes={text!r}: give a signed permutation of "
                                "x,y,z such as x,-z,y")
    return m


def dead_zone(u: np.ndarray, d: float) -> np.ndarray:
    """Scaled dead zone: 0 inside +-d, linear to 1 at |u| = 1, limited to +-2."""
    out = np.sign(u) * np.maximum(np.abs(u) - d, 0.0) / (1.0 - d)
    return np.clip(out, -2.0, 2.0)


def integrate_quat(q: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """Rotate orientation ``q`` (w, x, y, z) by a world-frame angular velocity for ``dt``."""
    angle = float(np.linalg.norm(omega)) * dt
    if angle == 0.0:
        return q
    out = rot.mul(rot.from_axis_angle(omega / np.linalg.norm(omega), angle), q)
    return out / np.linalg.norm(out)


class SpaceMouseDevice(Device):
    scheme = "spacemouse"
    kind = "pose"
    description = "3Dconnexion SpaceMouse (hidapi), rate-controlled pose"
    USB_IDS = tuple(UsbId(vid, pid, name if name.startswith("3Dconnexion") else
                          f"3Dconnexion {name}") for (vid, pid), (name, _) in MODELS.items())
    BUS = "hid"
    OPTIONS: ClassVar[tuple[Option, ...]] = (
        Option("emulate", str, "", "replay this capture file (one hex report per line) "
                                   "through a fake hidapi instead of a real device"),
        Option("emulate_rate", float, 125.0, "reports per second when replaying", min=1.0,
               max=10_000.0),
        Option("speed", float, 0.5, "m/s at full deflection (gain)", min=0.0),
        Option("rot_speed", float, 1.5, "rad/s at full deflection", min=0.0),
        Option("deadzone", float, 0.05, "dead zone, fraction of full scale", min=0.0, max=0.9),
        Option("full_scale", float, 350.0, "counts at full deflection", min=1.0),
        Option("axes", str, "x,-z,y", "world x,y,z as signed HID axes (see the docstring)"),
        Option("rotation", bool, True, "integrate rotations into the orientation"),
        Option("limit", float, 1.0, "position is kept within +-limit m per axis", min=0.0),
        Option("idle_ms", float, 20.0, "while moving, a sample at least this often (ms)",
               min=1.0, max=1000.0),
        Option("layout", str, "auto", "report layout: auto (by model), split or combined",
               choices=("auto", SPLIT, COMBINED)),
    )
    SPEC = DeviceSpec(workspace_min=(-1.0, -1.0, -1.0), workspace_max=(1.0, 1.0, 1.0))

    def __init__(self, target: str = "", **kw: Any) -> None:
        super().__init__(target, **kw)
        self.serial = target.strip("/")
        self._axes_m = axis_matrix(self.options["axes"], self.url)
        self._rot_m = self._axes_m * np.linalg.det(self._axes_m)  # pseudo-vectors
        self._fake = None
        if self.options["emulate"]:
            from devices.emulators.spacemouse import capture_api

            self._fake = capture_api(self.options["emulate"], self.options["emulate_rate"])
        lim = self.options["limit"]
        self.info.spec = self.info.spec.updated({"workspace_min": (-lim,) * 3,
                                                 "workspace_max": (lim,) * 3})
        self._dev: Any = None
        self._api: Any = None
        self._layout = "auto"
        self._reset_state()

    def _reset_state(self) -> None:
        self.axes = np.zeros(6, dtype=np.int64)
        self.buttons = 0
        self.position = np.zeros(3)
        self.orientation = np.array([1.0, 0.0, 0.0, 0.0])
        self._vel = np.zeros(3)
        self._omega = np.zeros(3)
        self._last_ns: int | None = None

    # ------------------------------------------------------------------ connection
    def _connect(self) -> None:
        if self._api is None:  # kept for reconnects
            self._api = hidio.hid_api(self._fake)
        api = self._api
        found = hidio.enumerate_ids(api, MODELS, self.serial)
        chosen = hidio.pick_interface(found, USAGE_PAGE, USAGE)
        if not chosen:
            raise hidio.not_found(self.url, "SpaceMouse", self.serial)
        info = chosen[0]
        self._dev = hidio.open_path(api, info, self.url)
        model, layout = MODELS[(info["vendor_id"], info["product_id"])]
        self._layout = layout if self.options["layout"] == "auto" else self.options["layout"]
        self.info.model = model
        self.info.serial = str(info.get("serial_number") or "") or None
        self.info.port = hidio.as_text(info["path"])
        self._last_ns = None

    def _disconnect(self) -> None:
        hidio.close_quietly(self._dev)
        self._dev = None

    # ------------------------------------------------------------------ reading
    def _read(self) -> list[Sample]:
        idle = self.options["idle_ms"] / 1000.0
        report = hidio.read_report(self._dev, min(idle, 0.05))
        now = self.clock.now_ns()
        if not report:
            moving = bool(self._vel.any() or self._omega.any())
            return self._emit(now) if moving else []
        self.counters.bytes += len(report)
        decoded = parse_report(report, self._layout)
        if not decoded:
            return []
        self.counters.frames += 1
        self._advance(now)
        if "translation" in decoded:
            self.axes[:3] = decoded["translation"]
        if "rotation" in decoded:
            self.axes[3:] = decoded["rotation"]
        if "buttons" in decoded:
            self.buttons = decoded["buttons"]
        self._update_rates()
        return self._emit(now, advanced=True)

    def _update_rates(self) -> None:
        o = self.options
        u = dead_zone(self.axes / o["full_scale"], o["deadzone"])
        self._vel = o["speed"] * (self._axes_m @ u[:3])
        self._omega = (o["rot_speed"] * (self._rot_m @ u[3:]) if o["rotation"]
                       else np.zeros(3))

    def _advance(self, now_ns: int) -> None:
        """Integrate the velocities in effect since the last sample up to ``now_ns``."""
        if self._last_ns is not None:
            dt = min(max(now_ns - self._last_ns, 0) * 1e-9, 0.1)
            lim = self.options["limit"]
            self.position = np.clip(self.position + self._vel * dt, -lim, lim)
            self.orientation = integrate_quat(self.orientation, self._omega, dt)
        self._last_ns = now_ns

    def _emit(self, now_ns: int, advanced: bool = False) -> list[Sample]:
        if not advanced:
            self._advance(now_ns)
        extras = {"axes": self.axes.tolist(), "velocity": self._vel.tolist(),
                  "angular_velocity": self._omega.tolist()}
        return list(self.pose_samples(self.position[None, :], now_ns,
                                      orientation=self.orientation[None, :],
                                      buttons=[self.buttons], extras=[extras]))

    def recenter(self) -> None:
        """Put the integrated pose back at the origin (e.g. bound to a button by the caller)."""
        self.position = np.zeros(3)
        self.orientation = np.array([1.0, 0.0, 0.0, 0.0])
