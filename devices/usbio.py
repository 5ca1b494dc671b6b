"""pyusb access for USB drivers: which backend they talk through, and pyusb errors as
one-line user errors.

:func:`usb_backend` returns, in order: the backend the driver was given (its ``?emulate=``
option, e.g. ``devices.emulators.falcon.FalconBackend``), one installed with :func:`using`
(tests), or libusb 1.0 from the PyPI package ``libusb-package`` (no system libusb needed),
else whatever pyusb finds.
"""

from __future__ import annotations

import errno
from typing import Any

from devices.errors import (
    PERMISSION_HINT,
    DeviceError,
    DeviceNotFound,
    DevicePermissionError,
    Disconnected,
)
from devices.override import Override

GONE = (errno.ENODEV, errno.EIO, errno.EPIPE, errno.ENOENT, errno.ESHUTDOWN)
_override = Override()
using = _override.using  # ``with usbio.using(backend):`` makes usb_backend() return it


def usb_backend(fake: Any = None) -> Any:
    chosen = _override.pick(fake)
    if chosen is not None:
        return chosen
    try:
        import libusb_package

        backend = libusb_package.get_libusb1_backend()
    except ImportError:
        backend = None
    if backend is None:
        import usb.backend.libusb1

        backend = usb.backend.libusb1.get_backend()
    if backend is None:
        raise DeviceError("no libusb backend found: pip install libusb-package "
                          "(or install the system libusb-1.0)")
    return backend


def open_error(exc: Exception, owner: str, what: str) -> DeviceError:
    """A pyusb error while opening/claiming ``what`` as a one-line user error."""
    code = getattr(exc, "errno", None)
    text = getattr(exc, "strerror", None) or str(exc)
    if code in (errno.EACCES, errno.EPERM) or "Access denied" in text:
        return DevicePermissionError(f"{owner}: permission denied on {what}: " + PERMISSION_HINT)
    if code == errno.EBUSY:
        return DeviceError(f"{owner}: {what} is busy (another program or a kernel driver has "
                           "it)")
    if code in GONE:
        return DeviceNotFound(f"{owner}: {what} vanished while being opened (unplugged?)")
    return DeviceError(f"{owner}: cannot open {what}: {text}")


def lost(exc: Exception) -> bool:
    """Whether a pyusb error during I/O means the device is gone."""
    return getattr(exc, "errno", None) in GONE or "No such device" in str(exc)


def as_disconnect(exc: Exception) -> Disconnected:
    return Disconnected(f"USB: {getattr(exc, 'strerror', None) or exc}")
