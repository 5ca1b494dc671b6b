"""Force Dimension omega.x, sigma.x, delta.x, lambda.x and the Novint Falcon through the
Force Dimension SDK: ``forcedimension://[INDEX]``.

Talks through the PyPI package forcedimension-core (``pip install
'interact[forcedimension]'``), ctypes bindings of the SDK's libdrd (the SDK itself comes
from Force Dimension; the package finds it through ``FDSDK`` or the usual library paths).
INDEX is the SDK's device index (0 = the first device, as ``dhdOpenID``).

The reader thread runs the haptic loop the vendor's samples run: per cycle
``dhdGetPosition``, ``dhdGetLinearVelocity``, ``dhdGetButtonMask`` and ``dhdSetForce`` with
the latest commanded force, paced to ``rate`` Hz. A call returning -1 is an SDK error:
``dhdErrorGetLast`` says which; a lost device (COM, TIMEOUT, NO_DEVICE_FOUND) is a
disconnect, and the base reconnects (``dhdOpenID`` again).

Frames: the SDK's device frame is x toward the user, y to the right, z up; samples are in
this project's handle frame (x right, y up, z toward the user, as the Falcon and OpenHaptics
report), so the same coupling works for every handle: (x, y, z) = (y_fd, z_fd, x_fd), and
forces go back the same way. Limits: the SDK's force limit when one is set
(``dhdGetMaxForce`` > 0), else the model's nominal continuous force; stiffness and
workspace are the datasheet figures of the model ``dhdGetSystemType`` names.
"""

from __future__ import annotations

import time
from typing import Any, ClassVar

import numpy as np

from devices import vendor
from devices.base import Device, DeviceSpec, Option, UsbId
from devices.errors import DeviceNotFound, Disconnected, HandshakeError
from devices.samples import Sample

# the SDK's DeviceType ids -> (name, nominal continuous force N, stiffness N/m, workspace
# half-extent m), from the models' datasheets
MODELS: dict[int, tuple[str, float, float, float]] = {
    33: ("omega.3", 12.0, 14500.0, 0.055), 34: ("omega.6", 12.0, 14500.0, 0.055),
    36: ("omega.6 left", 12.0, 14500.0, 0.055), 35: ("omega.7", 12.0, 14500.0, 0.055),
    37: ("omega.7 left", 12.0, 14500.0, 0.055), 63: ("delta.3", 20.0, 14500.0, 0.13),
    206: ("sigma.3", 20.0, 14500.0, 0.065), 104: ("sigma.7", 20.0, 14500.0, 0.065),
    105: ("sigma.7 left", 20.0, 14500.0, 0.065), 203: ("lambda.3", 20.0, 14500.0, 0.065),
    108: ("lambda.7", 20.0, 14500.0, 0.065), 109: ("lambda.7 left", 20.0, 14500.0, 0.065),
    60: ("Novint Falcon", 8.9, 1500.0, 0.05),
}
LOST_ERRORS = {"COM", "TIMEOUT", "NO_DEVICE_FOUND", "DEVICE_NOT_READY"}
# SDK frame -> handle frame: handle = SDK_TO_HANDLE @ sdk
SDK_TO_HANDLE = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


class ForceDimensionDevice(Device):
    scheme = "forcedimension"
    kind = "handle"
    description = "Force Dimension omega/sigma/delta/lambda, Falcon (forcedimension-core)"
    OPTIONS: ClassVar[tuple[Option, ...]] = (
        Option("emulate", bool, False, "an emulated omega.3 behind a fake forcedimension-core"),
        Option("rate", float, 1000.0, "haptic loop rate (Hz)", min=10.0, max=10000.0),
    )
    SPEC = DeviceSpec(max_force=12.0, max_stiffness=14500.0, workspace_radius=0.055)
    USB_IDS = (UsbId(0x1451, None, "Force Dimension haptic device"),)
    BUS = "usb"

    def __init__(self, target: str = "", **kw: Any) -> None:
        super().__init__(target, **kw)
        self.index = self._device_index(target)
        self.emulator: Any = None
        if self.options["emulate"]:
            from devices.emulators.forcedimension import FakeForceDimension

            self.emulator = FakeForceDimension()
        self._dhd: Any = None
        self._id = -1
        self._force = np.zeros(3)  # SDK frame
        self._next = 0.0

    def _sdk_error(self, what: str) -> str:
        dhd = self._dhd
        return f"{what}: {dhd.errorGetLastStr()} ({dhd.errorGetLast().name})"

    def _connect(self) -> None:
        self._dhd = dhd = vendor.sdk(vendor.FORCEDIMENSION, self.url, self.emulator).dhd
        count = dhd.getDeviceCount()
        if count <= self.index:
            raise DeviceNotFound(f"{self.url}: no Force Dimension device #{self.index} (the SDK "
                                 f"sees {max(count, 0)}; plugged in, powered, and the USB "
                                 "device readable? see configs/udev/70-interact.rules)")
        dev_id = dhd.openID(self.index)
        if dev_id < 0:
            raise HandshakeError(f"{self.url}: {self._sdk_error('dhdOpenID failed')}")
        self._id = dev_id
        try:
            kind = int(dhd.getSystemType(dev_id))
            name, force, stiffness, half = MODELS.get(kind, (dhd.getSystemName(dev_id) or
                                                             f"type {kind}", 12.0, 14500.0, 0.05))
            limit = float(dhd.getMaxForce(dev_id))
            serial = dhd.getSerialNumber(dev_id)
            self.info.model = f"Force Dimension {name}"
            self.info.serial = str(serial) if serial and serial > 0 else None
            self.info.port = f"SDK device #{self.index}"
            self.info.rate_hz = self.options["rate"]
            self.info.spec = self.info.spec.updated({
                "max_force": limit if limit > 0 else force, "max_stiffness": stiffness,
                "workspace_radius": half, "workspace_min": (-half,) * 3,
                "workspace_max": (half,) * 3})
            if dhd.enableForce(True, dev_id) < 0:
                raise HandshakeError(f"{self.url}: {self._sdk_error('dhdEnableForce failed')}")
        except BaseException:
            self._disconnect()
            raise
        self._next = time.monotonic()

    def _disconnect(self) -> None:
        if self._dhd is not None and self._id >= 0:
            try:  # the reader has stopped: the zero goes out from here, then the close
                self._dhd.setForce([0.0, 0.0, 0.0], self._id)
                self._dhd.close(self._id)
            except Exception:  # noqa: BLE001 - the device may be gone already
                pass
        self._id = -1

    def _check(self, ret: int, call: str) -> None:
        if ret >= 0:
            return
        err = self._dhd.errorGetLast()
        if err.name in LOST_ERRORS:
            raise Disconnected(self._sdk_error(f"{call} failed"))
        raise HandshakeError(f"{self.url}: {self._sdk_error(f'{call} failed')}")

    def _read(self) -> list[Sample]:
        delay = self._next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        self._next = max(self._next + 1.0 / self.options["rate"], time.monotonic() - 0.05)
        dhd, dev_id = self._dhd, self._id
        pos, vel = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        self._check(dhd.getPosition(pos, dev_id), "dhdGetPosition")
        self._check(dhd.getLinearVelocity(vel, dev_id), "dhdGetLinearVelocity")
        buttons = int(dhd.getButtonMask(dev_id))
        force = self._force
        self._check(dhd.setForce(force.tolist(), dev_id), "dhdSetForce")
        t_ns = self.clock.now_ns()
        self.counters.frames += 1
        return list(self.handle_samples((SDK_TO_HANDLE @ pos)[None, :], t_ns,
                                        velocity=(SDK_TO_HANDLE @ vel)[None, :],
                                        buttons=[buttons],
                                        force_command=(SDK_TO_HANDLE @ force)[None, :]))

    def _send_force(self, force: np.ndarray) -> None:
        self._force = SDK_TO_HANDLE.T @ np.asarray(force, float)  # one array: read whole
