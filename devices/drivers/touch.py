"""3D Systems Touch / Touch X (and older Phantoms) through OpenHaptics: ``touch://[NAME]``.

Talks through the PyPI package pyOpenHaptics (``pip install 'interact[touch]'``), which
wraps 3D Systems' HD library (libHD.so; OpenHaptics and the Touch device driver come from
3D Systems and are not on PyPI). NAME is the device name configured with the vendor's
Touch Setup tool (default "Default Device").

As in the vendor's samples, the HD servo thread (about 1 kHz) runs a callback between
``hdBeginFrame`` and ``hdEndFrame``; ours reads the transform, velocity and buttons, renders
the latest commanded force, and hands the state to the reader thread, which makes samples.
When the HD library reports an error (the device unplugged, a force or comm error), the
package's callback wrapper ends the callback: no state for ``silence`` s is a disconnect,
and the base reconnects by initialising the device again.

Device frame of the samples: OpenHaptics' own (x to the user's right, y up, z toward the
user), in metres (HD reports mm), origin at the centre of the usable workspace the device
reports. Limits come from the device: ``HD_NOMINAL_MAX_CONTINUOUS_FORCE`` (or the peak
``HD_NOMINAL_MAX_FORCE`` with ``force_limit=peak``), ``HD_NOMINAL_MAX_STIFFNESS`` and
``HD_NOMINAL_MAX_DAMPING`` (per mm, converted to per m), ``HD_USABLE_WORKSPACE_DIMENSIONS``.
pyOpenHaptics has no getter for those (nor for the velocity): they are read with its own
``hd._get_doublev`` helper, the one its public getters use.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import io
import threading
import time
from typing import Any, ClassVar

import numpy as np

from devices import vendor
from devices.base import Device, DeviceSpec, Option, UsbId
from devices.errors import DeviceNotFound, Disconnected, HandshakeError
from devices.samples import Sample

MM = 1e-3
ZERO_WAIT = 0.5  # s closing waits for the servo to render a zero before stopping it


class TouchDevice(Device):
    scheme = "touch"
    kind = "handle"
    description = "3D Systems Touch / Touch X / Phantom (OpenHaptics via pyOpenHaptics)"
    OPTIONS: ClassVar[tuple[Option, ...]] = (
        Option("emulate", bool, False, "an emulated Touch behind a fake pyOpenHaptics"),
        Option("force_limit", str, "continuous", "which nominal force limit the coupling "
               "respects", choices=("continuous", "peak")),
        Option("silence", float, 0.25, "seconds without a servo tick = disconnected (s)",
               min=0.01),
    )
    # OpenHaptics' Touch driver opens it as /dev/ttyACM* (2988:0302, 0303, 0304 seen); the
    # device is named in Touch Setup, not by its port
    USB_IDS = (UsbId(0x2988, None, "3D Systems Touch / Touch X", url="touch://"),)
    BUS = "serial"
    # the Touch's datasheet figures; replaced by what the device reports on connect
    SPEC = DeviceSpec(max_force=0.88, max_stiffness=1260.0, max_damping=None,
                      workspace_min=(-0.08, -0.06, -0.035), workspace_max=(0.08, 0.06, 0.035))

    def __init__(self, target: str = "", **kw: Any) -> None:
        super().__init__(target, **kw)
        self.device_name = target.strip("/") or "Default Device"
        self.emulator: Any = None
        if self.options["emulate"]:
            from devices.emulators.openhaptics import FakeOpenHaptics

            self.emulator = FakeOpenHaptics()
        self._sdk: Any = None
        self._handle: Any = None
        self._callback: Any = None  # the ctypes callback: must outlive the scheduler
        self._center = np.zeros(3)
        self._force = (0.0, 0.0, 0.0)
        self._states: collections.deque[tuple[int, np.ndarray, np.ndarray, int]] = (
            collections.deque(maxlen=1000))
        self._ready = threading.Event()
        self._zeroed = threading.Event()  # a servo tick rendered a zero force
        self._last_tick = time.monotonic()

    # ------------------------------------------------------------------ connection
    def _quiet(self, fn: Any, *args: Any) -> Any:
        """Call a pyOpenHaptics function that prints (init, enable): keep stdout clean."""
        with contextlib.redirect_stdout(io.StringIO()):
            return fn(*args)

    def _connect(self) -> None:
        self._sdk = sdk = vendor.sdk(vendor.OPENHAPTICS, self.url, self.emulator)
        hd = sdk.hd
        handle = self._quiet(hd.init_device, self.device_name)
        if handle is None or handle == hd.HD_BAD_HANDLE:
            raise DeviceNotFound(f"{self.url}: OpenHaptics could not initialise device "
                                 f"{self.device_name!r} (plugged in, set up with Touch Setup, "
                                 "and /dev/ttyACM* readable? see configs/udev/70-interact.rules)")
        self._handle = handle
        try:
            self.info.model = f"{hd.get_vendor()} {hd.get_model()}".strip()
            self.info.port = self.device_name
            self.info.rate_hz = 1000.0
            self._read_limits(hd)
            self._quiet(hd.enable_force)
            self._states.clear()
            self._last_tick = time.monotonic()
            self._callback = sdk.hd_callback.hd_callback(self._servo)
            hd.start_scheduler()
            if self._quiet(hd.get_error):
                raise HandshakeError(f"{self.url}: the HD scheduler did not start "
                                     "(another program may hold the device)")
            sdk.hd_callback.hdAsyncSheduler(self._callback)
        except BaseException:
            self._disconnect()
            raise

    def _read_limits(self, hd: Any) -> None:
        def one(code: int) -> float:
            return float(hd._get_doublev(code, ctypes.c_double).value)

        box = np.array(list(hd._get_doublev(hd.HD_USABLE_WORKSPACE_DIMENSIONS,
                                            ctypes.c_double * 6))) * MM
        lo, hi = box[:3], box[3:]
        self._center = (lo + hi) / 2
        force = one(hd.HD_NOMINAL_MAX_FORCE if self.options["force_limit"] == "peak"
                    else hd.HD_NOMINAL_MAX_CONTINUOUS_FORCE)
        self.info.spec = self.info.spec.updated({
            "max_force": force,
            "max_stiffness": one(hd.HD_NOMINAL_MAX_STIFFNESS) / MM,
            "max_damping": one(hd.HD_NOMINAL_MAX_DAMPING) / MM or None,
            "workspace_min": tuple((lo - self._center).tolist()),
            "workspace_max": tuple((hi - self._center).tolist()),
            "workspace_radius": float(np.min(hi - lo) / 2)})

    def _disconnect(self) -> None:
        sdk, handle = self._sdk, self._handle
        self._handle = None
        if sdk is None or handle is None:
            return
        with self._force_lock:  # the last force the servo renders is a zero
            self._force = (0.0, 0.0, 0.0)
            self._zeroed.clear()
        self._zeroed.wait(ZERO_WAIT)  # not at all if the device is gone
        with contextlib.suppress(Exception):  # the device may be gone already
            sdk.hd.stop_scheduler()
        with contextlib.suppress(Exception):
            sdk.hd.close_device(handle)

    # ------------------------------------------------------------------ servo thread
    def _servo(self) -> None:
        """One HD servo tick (inside the frame the package's wrapper opens and closes)."""
        hd = self._sdk.hd
        m = hd.get_transform()  # column-major 4x4, translation in m[3][0..2], mm
        pos = np.array([m[3][0], m[3][1], m[3][2]]) * MM
        vel = np.array(list(hd._get_doublev(hd.HD_CURRENT_VELOCITY, ctypes.c_double * 3))) * MM
        buttons = int(hd.get_buttons())
        with self._force_lock:  # read and rendered as one step: closing cannot come between
            force = self._force
            hd.set_force(list(force))
            if not any(force):
                self._zeroed.set()
        self._states.append((self.clock.now_ns(), pos, vel, buttons))
        self._ready.set()

    # ------------------------------------------------------------------ reader thread
    def _read(self) -> list[Sample]:
        self._ready.wait(0.05)
        self._ready.clear()
        states = []
        while self._states:
            states.append(self._states.popleft())
        now = time.monotonic()
        if not states:
            if now - self._last_tick > self.options["silence"]:
                raise Disconnected(f"no OpenHaptics servo tick for "
                                   f"{self.options['silence']:g} s (device error or unplugged)")
            return []
        self._last_tick = now
        self.counters.frames += len(states)
        force = np.array(self._force)
        out: list[Sample] = []
        for t_ns, pos, vel, buttons in states:
            out += self.handle_samples((pos - self._center)[None, :], t_ns,
                                       velocity=vel[None, :], buttons=[buttons],
                                       force_command=force[None, :])
        return out

    def _send_force(self, force: np.ndarray) -> None:
        self._force = tuple(float(v) for v in force)  # one tuple: the servo reads it whole
