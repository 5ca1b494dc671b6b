"""The device layer: force sensors, pose inputs and haptic handles behind one interface.

``devices.open(url)`` returns an opened :class:`Device`; see ``devices/README.md`` for how to
write a driver and its emulator. This package knows bytes and hardware, nothing about physics.
"""

from devices.base import Counters, Device, DeviceEvent, DeviceInfo, DeviceSpec, Option
from devices.calibration import Calibration
from devices.clock import SimClock, WallClock
from devices.errors import (
    DeviceError,
    DeviceNotFound,
    DeviceOptionError,
    DevicePermissionError,
    Disconnected,
    HandshakeError,
)
from devices.registry import create, open, parse_url, register, schemes
from devices.samples import ForceSample, HandleSample, PoseSample, Sample

__all__ = [
    "Calibration", "Counters", "Device", "DeviceError", "DeviceEvent", "DeviceInfo",
    "DeviceNotFound", "DeviceOptionError", "DevicePermissionError", "DeviceSpec",
    "Disconnected", "ForceSample", "HandleSample", "HandshakeError", "Option", "PoseSample",
    "Sample", "SimClock", "WallClock", "create", "open", "parse_url", "register", "schemes",
]
