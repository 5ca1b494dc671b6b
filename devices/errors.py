"""Device errors: every one the user can fix is an :class:`common.errors.UserError`.

The CLI prints those as one line, so each message names the URL or port and says what to do.
"""

from __future__ import annotations

from common.errors import UserError


class DeviceError(UserError):
    """A device could not be opened, configured or read."""


class DeviceNotFound(DeviceError):
    """The port or device is absent (unplugged, wrong path, wrong serial number)."""


class DevicePermissionError(DeviceError):
    """The port exists but this user may not open it (dialout group / udev rule missing)."""


class HandshakeError(DeviceError):
    """The device did not answer its set-up handshake, or answered wrongly."""


class DeviceOptionError(DeviceError):
    """A URL query option or device-file key is unknown or has a bad value."""


class Disconnected(Exception):  # noqa: N818 - a condition, not a user error
    """Raised inside a driver's reader when the port vanished; the base class reconnects."""


PERMISSION_HINT = (
    "add your user to the 'dialout' group (sudo usermod -aG dialout $USER, then log in again) "
    "or install configs/udev/70-interact.rules (sudo cp configs/udev/70-interact.rules "
    "/etc/udev/rules.d/ && sudo udevadm control --reload && sudo udevadm trigger)"
)
