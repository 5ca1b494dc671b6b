"""A fake forcedimension-core for an emulated device, below the driver: ``.dhd`` offers the
calls of the package's ``forcedimension_core.dhd`` the driver uses (``getDeviceCount``,
``openID``, ``getSystemType``, ``getSystemName``, ``getSerialNumber``, ``getMaxForce``,
``enableForce``, ``getPosition``, ``getLinearVelocity``, ``getButtonMask``, ``setForce``,
``close``, ``errorGetLast``, ``errorGetLastStr``) with the SDK's conventions: calls return
-1 on error and leave the reason in the last error; positions in m in the SDK frame (x
toward the user, y right, z up); outputs are written into the caller's list.

The arm moves as the emulated hand holds it: one mass per axis on a spring to the hand
position, pushed by the force last set, stepped on the wall clock between calls.
:meth:`EmulatedFD.unplug` makes every call fail with ``COM``, as a pulled cable does.
"""

from __future__ import annotations

import time
import types
from enum import IntEnum

import numpy as np


class ErrorNum(IntEnum):
    """The subset of forcedimension_core.constants.ErrorNum the fake reports."""

    NO_ERROR = 0
    COM = 2
    NO_DEVICE_FOUND = 5
    INVALID_INDEX = 15


class EmulatedFD:
    """One device on the fake SDK: an omega.3 by default."""

    def __init__(self, *, system_type: int = 33, name: str = "omega.3", serial: int = 11001,
                 hand: tuple[float, float, float] = (0.0, 0.0, 0.0), mass: float = 0.2,
                 hand_stiffness: float = 400.0, hand_damping: float = 6.0) -> None:
        self.system_type, self.name, self.serial = system_type, name, serial
        self.hand = np.asarray(hand, float)  # SDK frame, m
        self.mass, self.hand_stiffness, self.hand_damping = mass, hand_stiffness, hand_damping
        self.plugged = True
        self.is_open = False
        self.force_enabled = False
        self.buttons = 0
        self.x = np.zeros(3)
        self.v = np.zeros(3)
        self.force = np.zeros(3)
        self.forces: list[tuple[float, float, float]] = []
        self._t: float | None = None

    def unplug(self) -> None:
        self.plugged = False
        self.is_open = False

    def plug(self) -> None:
        self.plugged = True

    def advance(self) -> None:
        """Integrate the arm up to now (1 ms sub-steps)."""
        now = time.monotonic()
        if self._t is None:
            self._t = now
        steps = min(int((now - self._t) / 1e-3), 1000)
        f = self.force if self.force_enabled else np.zeros(3)
        for _ in range(steps):
            a = f - self.hand_stiffness * (self.x - self.hand) - self.hand_damping * self.v
            self.v = self.v + a / self.mass * 1e-3
            self.x = self.x + self.v * 1e-3
        self._t += steps * 1e-3


class FakeForceDimension:
    """What :func:`devices.vendor.sdk` returns in place of forcedimension-core."""

    def __init__(self, *devices: EmulatedFD) -> None:
        self.devices = list(devices) or [EmulatedFD()]
        self._error = ErrorNum.NO_ERROR
        self.dhd = types.SimpleNamespace(**{name: getattr(self, name) for name in (
            "getDeviceCount", "openID", "close", "getSystemType", "getSystemName",
            "getSerialNumber", "getMaxForce", "enableForce", "getPosition",
            "getLinearVelocity", "getButtonMask", "setForce", "errorGetLast",
            "errorGetLastStr")})

    def _fail(self, err: ErrorNum) -> int:
        self._error = err
        return -1

    def _dev(self, dev_id: int) -> EmulatedFD | None:
        if not 0 <= dev_id < len(self.devices):
            self._fail(ErrorNum.INVALID_INDEX)
            return None
        d = self.devices[dev_id]
        if not d.plugged or not d.is_open:
            self._fail(ErrorNum.COM)
            return None
        return d

    def errorGetLast(self) -> ErrorNum:  # noqa: N802 - the SDK's names
        return self._error

    def errorGetLastStr(self) -> str:  # noqa: N802
        return {ErrorNum.NO_ERROR: "no error", ErrorNum.COM: "communication error",
                ErrorNum.NO_DEVICE_FOUND: "no device found",
                ErrorNum.INVALID_INDEX: "invalid index"}[self._error]

    def getDeviceCount(self) -> int:  # noqa: N802
        return sum(d.plugged for d in self.devices)

    def openID(self, index: int) -> int:  # noqa: N802
        plugged = [i for i, d in enumerate(self.devices) if d.plugged]
        if index >= len(plugged):
            return self._fail(ErrorNum.NO_DEVICE_FOUND)
        d = self.devices[plugged[index]]
        d.is_open, d._t = True, None
        return plugged[index]

    def close(self, dev_id: int = -1) -> int:
        d = self._dev(dev_id)
        if d is None:
            return -1
        d.is_open = False
        d.force_enabled = False
        return 0

    def getSystemType(self, dev_id: int = -1) -> int:  # noqa: N802
        d = self._dev(dev_id)
        return -1 if d is None else d.system_type

    def getSystemName(self, dev_id: int = -1) -> str | None:  # noqa: N802
        d = self._dev(dev_id)
        return None if d is None else d.name

    def getSerialNumber(self, dev_id: int = -1) -> int:  # noqa: N802
        d = self._dev(dev_id)
        return -1 if d is None else d.serial

    def getMaxForce(self, dev_id: int = -1) -> float:  # noqa: N802
        return -1.0  # no limit set: the full range

    def enableForce(self, enable: bool, dev_id: int = -1) -> int:  # noqa: N802
        d = self._dev(dev_id)
        if d is None:
            return -1
        d.force_enabled = bool(enable)
        return 0

    def getPosition(self, out: list[float], dev_id: int = -1) -> int:  # noqa: N802
        d = self._dev(dev_id)
        if d is None:
            return -1
        d.advance()
        out[0], out[1], out[2] = d.x.tolist()
        return 0

    def getLinearVelocity(self, out: list[float], dev_id: int = -1) -> int:  # noqa: N802
        d = self._dev(dev_id)
        if d is None:
            return -1
        out[0], out[1], out[2] = d.v.tolist()
        return 0

    def getButtonMask(self, dev_id: int = -1) -> int:  # noqa: N802
        d = self._dev(dev_id)
        return 0 if d is None else d.buttons

    def setForce(self, f: list[float], dev_id: int = -1) -> int:  # noqa: N802
        d = self._dev(dev_id)
        if d is None:
            return -1
        d.force = np.asarray(f, float)
        d.forces.append(tuple(d.force.tolist()))
        return 0
