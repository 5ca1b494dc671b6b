"""A fake pyOpenHaptics for an emulated Touch, below the driver: ``.hd`` and ``.hd_callback``
offer the calls of the PyPI package's modules (``init_device``, ``get_transform``,
``set_force``, ``start_scheduler``, ``hd_callback``, ``hdAsyncSheduler``, ``_get_doublev``,
the ``HD_*`` constants), with the HD library's behaviour: a servo thread at 1 kHz runs the
scheduled callback between frames, and an error (the device unplugged) ends it, as the
package's wrapper returns ``HD_CALLBACK_DONE`` when ``hdGetError`` reports one.

The arm is one mass per axis held by the emulated hand (a spring to the hand position plus
damping) and pushed by the rendered force, so a force the driver sends comes back as motion.
Figures are the Touch's: 3.3 N peak, 0.88 N continuous, 1.26 N/mm, a 160 x 120 x 70 mm
usable workspace (HD reports it as min xyz, max xyz in mm, not centred on the origin).
"""

from __future__ import annotations

import ctypes
import functools
import threading
import time
import types
from collections.abc import Callable
from typing import Any

import numpy as np

CONSTANTS = {
    "HD_SUCCESS": 0x000, "HD_BAD_HANDLE": 0xFFFF, "HD_COMM_ERROR": 0x0302,
    "HD_CALLBACK_DONE": 0, "HD_CALLBACK_CONTINUE": 1, "HD_CURRENT_BUTTONS": 0x2000,
    "HD_CURRENT_POSITION": 0x2050, "HD_CURRENT_VELOCITY": 0x2051,
    "HD_CURRENT_TRANSFORM": 0x2052, "HD_USABLE_WORKSPACE_DIMENSIONS": 0x2551,
    "HD_NOMINAL_MAX_STIFFNESS": 0x2602, "HD_NOMINAL_MAX_DAMPING": 0x2609,
    "HD_NOMINAL_MAX_FORCE": 0x2603, "HD_NOMINAL_MAX_CONTINUOUS_FORCE": 0x2604,
    "HD_CURRENT_FORCE": 0x2700, "HD_FORCE_OUTPUT": 0x4000,
}
C = types.SimpleNamespace(**CONSTANTS)


class EmulatedTouch:
    """The device behind the fake HD library: state, limits, and the servo thread."""

    def __init__(self, *, name: str = "Default Device", max_force: float = 3.3,
                 continuous_force: float = 0.88, stiffness_n_per_mm: float = 1.26,
                 damping_ns_per_mm: float = 0.0, hand: tuple[float, float, float] = (0, 0, 0),
                 mass: float = 0.045, hand_stiffness: float = 300.0, hand_damping: float = 3.0,
                 rate_hz: float = 1000.0) -> None:
        self.name = name
        self.workspace_mm = (-80.0, -60.0, -75.0, 80.0, 60.0, -5.0)
        lo, hi = np.array(self.workspace_mm[:3]), np.array(self.workspace_mm[3:])
        self.center_mm = (lo + hi) / 2
        self.limits = {C.HD_NOMINAL_MAX_FORCE: max_force,
                       C.HD_NOMINAL_MAX_CONTINUOUS_FORCE: continuous_force,
                       C.HD_NOMINAL_MAX_STIFFNESS: stiffness_n_per_mm,
                       C.HD_NOMINAL_MAX_DAMPING: damping_ns_per_mm}
        self.hand = np.asarray(hand, float)  # m from the workspace centre, the user's hand
        self.mass, self.hand_stiffness, self.hand_damping = mass, hand_stiffness, hand_damping
        self.rate_hz = rate_hz
        self.buttons = 0
        self.plugged = True
        self.forces: list[tuple[float, float, float]] = []  # every force rendered, in order
        self.x = np.zeros(3)  # m from the workspace centre
        self.v = np.zeros(3)
        self.force = np.zeros(3)
        self.force_enabled = False
        self.initialised = False

    def unplug(self) -> None:
        self.plugged = False

    def plug(self) -> None:
        self.plugged = True

    def step(self, dt: float) -> None:
        f = self.force if self.force_enabled else np.zeros(3)
        a = (f - self.hand_stiffness * (self.x - self.hand) - self.hand_damping * self.v)
        self.v = self.v + a / self.mass * dt
        self.x = self.x + self.v * dt

    def position_mm(self) -> np.ndarray:
        return self.x * 1e3 + self.center_mm


class FakeOpenHaptics:
    """What :func:`devices.vendor.sdk` returns in place of pyOpenHaptics."""

    def __init__(self, device: EmulatedTouch | None = None) -> None:
        self.device = device or EmulatedTouch()
        self.hd = _FakeHd(self.device)
        self.hd_callback = types.SimpleNamespace(hd_callback=self.hd.wrap_callback,
                                                 hdAsyncSheduler=self.hd.schedule_async)


class _FakeHd:
    """The module ``pyOpenHaptics.hd`` over one :class:`EmulatedTouch`."""

    def __init__(self, device: EmulatedTouch) -> None:
        self.__dict__.update(CONSTANTS)
        self.device = device
        self.error = C.HD_SUCCESS
        self._callbacks: list[Callable[[], int]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    # --- device --------------------------------------------------------------------------
    def init_device(self, name: str = "Default Device") -> int | None:
        d = self.device
        if not d.plugged or name != d.name or d.initialised:
            print("Unable to initialize the device. Check the connection!")  # as the package
            return None
        d.initialised = True
        self.error = C.HD_SUCCESS
        return 1

    def close_device(self, handle: int) -> None:
        self.device.initialised = False
        self.device.force_enabled = False

    def enable_force(self) -> None:
        self.device.force_enabled = True
        print("Force feedback enabled!")  # the package prints this

    def get_error(self) -> bool:
        if not self.device.plugged:
            self.error = C.HD_COMM_ERROR
        return self.error != C.HD_SUCCESS

    def get_vendor(self) -> str:
        return "3D Systems"

    def get_model(self) -> str:
        return "Touch (emulated)"

    # --- state (inside a frame) --------------------------------------------------------
    def get_transform(self) -> Any:
        m = ((ctypes.c_double * 4) * 4)()
        for i in range(4):
            m[i][i] = 1.0
        p = self.device.position_mm()
        m[3][0], m[3][1], m[3][2] = p
        return m

    def get_buttons(self) -> int:
        return self.device.buttons

    def set_force(self, feedback: list[float]) -> None:
        f = np.asarray(feedback, float)
        self.device.force = f
        self.device.forces.append(tuple(f.tolist()))

    def _get_doublev(self, code: int, dtype: Any) -> Any:
        d = self.device
        out = dtype()
        if code == C.HD_CURRENT_VELOCITY:
            out[0], out[1], out[2] = d.v * 1e3
        elif code == C.HD_CURRENT_POSITION:
            out[0], out[1], out[2] = d.position_mm()
        elif code == C.HD_USABLE_WORKSPACE_DIMENSIONS:
            for i, v in enumerate(d.workspace_mm):
                out[i] = v
        elif code in d.limits:
            out.value = d.limits[code]
        return out

    # --- scheduler ---------------------------------------------------------------------
    def wrap_callback(self, fn: Callable[[], None]) -> Callable[[], int]:
        """``pyOpenHaptics.hd_callback.hd_callback``: a frame around ``fn``; DONE on error."""
        @functools.wraps(fn)
        def _callback() -> int:
            fn()
            return C.HD_CALLBACK_DONE if self.get_error() else C.HD_CALLBACK_CONTINUE
        return _callback

    def schedule_async(self, callback: Callable[[], int]) -> None:
        with self._lock:
            self._callbacks.append(callback)

    def start_scheduler(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._servo, name="fake HD servo", daemon=True)
        self._thread.start()

    def stop_scheduler(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        self._thread = None
        with self._lock:
            self._callbacks.clear()

    def _servo(self) -> None:
        period = 1.0 / self.device.rate_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            self.device.step(period)
            with self._lock:
                callbacks = list(self._callbacks)
            done = [cb for cb in callbacks if cb() == C.HD_CALLBACK_DONE]
            with self._lock:
                self._callbacks = [cb for cb in self._callbacks if cb not in done]
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.1:
                next_t = time.monotonic()
