"""hidapi access for HID drivers: where the ``hid`` module comes from, and finding, picking
and opening an interface with one-line errors.

Drivers never ``import hid`` themselves: they call :func:`hid_api`, which returns, in order,
the fake module the driver was given (its ``?emulate=`` option), the module installed with
:func:`using` (tests, notebooks), or the real ``hid`` module of the PyPI package ``hidapi``.
A fake (``devices.emulators.hidfake.FakeHidApi``) offers the same calls: ``enumerate(vid,
pid)`` and ``device()`` with ``open_path``, ``read(n, timeout_ms)``, ``write``, ``close``; so
the driver code above it is the code that runs against hardware.
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Iterable
from typing import Any

from devices.errors import (
    PERMISSION_HINT,
    DeviceError,
    DeviceNotFound,
    DevicePermissionError,
    Disconnected,
)
from devices.override import Override

_override = Override()
using = _override.using  # ``with hidio.using(fake):`` makes hid_api() return ``fake``


def hid_api(fake: Any = None) -> Any:
    """The hidapi module to use: ``fake``, else the one installed by :func:`using`, else ``hid``."""
    chosen = _override.pick(fake)
    if chosen is not None:
        return chosen
    try:
        import hid
    except ImportError as exc:  # the wheel is missing or its shared library failed to load
        raise DeviceError(f"hidapi is not usable ({exc}); install it: pip install hidapi") from None
    return hid


def as_text(value: Any) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return "" if value is None else str(value)


def enumerate_ids(api: Any, ids: Iterable[tuple[int, int]], serial: str = "") -> list[dict]:
    """Every interface whose (vendor id, product id) is in ``ids`` (and serial, if given)."""
    wanted = set(ids)
    vendors = sorted({v for v, _ in wanted})
    out = []
    for vid in vendors:
        for info in api.enumerate(vid, 0):
            if (info.get("vendor_id"), info.get("product_id")) not in wanted:
                continue
            if serial and as_text(info.get("serial_number")) != serial:
                continue
            out.append(info)
    return out


def pick_interface(entries: list[dict], usage_page: int, usage: int) -> list[dict]:
    """Group ``entries`` by physical device and keep one interface per device: the one with
    ``usage_page``/``usage`` (a receiver exposes several); where the platform reports no
    usages (all zero), the lowest interface number."""
    by_device: dict[tuple, list[dict]] = {}
    for e in entries:
        key = (e.get("vendor_id"), e.get("product_id"), as_text(e.get("serial_number")),
               _device_key(e.get("path")))
        by_device.setdefault(key, []).append(e)
    chosen = []
    for group in by_device.values():
        match = [e for e in group if e.get("usage_page") == usage_page and e.get("usage") == usage]
        if match:
            chosen.append(match[0])
        elif all(not e.get("usage_page") for e in group):
            chosen.append(min(group, key=lambda e: e.get("interface_number", 0)))
    return chosen


def _device_key(path: Any) -> str:
    """The part of a hidapi path naming the physical device, not the interface: for libusb
    paths ``bus-port:config.interface`` that is ``bus-port``; hidraw nodes are one each."""
    text = as_text(path)
    if ":" in text and not text.startswith("/"):
        return text.rsplit(":", 1)[0]
    return text


def open_path(api: Any, info: dict, owner: str) -> Any:
    """Open one enumerated interface; absent / permission / busy become one-line errors."""
    path = info["path"]
    dev = api.device()
    try:
        dev.open_path(path)
    except OSError as exc:
        text = as_text(path)
        denied = isinstance(exc, PermissionError) or exc.errno in (errno.EACCES, errno.EPERM)
        if denied or (text.startswith("/dev/") and os.path.exists(text)
                      and not os.access(text, os.R_OK | os.W_OK)):
            raise DevicePermissionError(f"{owner}: permission denied on {text}: "
                                        + PERMISSION_HINT) from None
        if text.startswith("/dev/") and not os.path.exists(text):
            raise DeviceNotFound(f"{owner}: {text} vanished before it could be opened "
                                 "(unplugged?)") from None
        raise DeviceError(f"{owner}: cannot open HID interface {text} ({exc}); another program "
                          "may hold it, or this user lacks access: " + PERMISSION_HINT) from None
    return dev


def not_found(owner: str, what: str, serial: str = "") -> DeviceNotFound:
    extra = f" with serial number {serial}" if serial else ""
    return DeviceNotFound(f"{owner}: no {what}{extra} found (plugged in? `interact devices list` "
                          "shows the HID devices)")


def read_report(dev: Any, timeout_s: float, size: int = 64) -> bytes:
    """One input report (b'' on timeout); a failed read means the device went away."""
    try:
        data = dev.read(size, max(1, int(timeout_s * 1000)))
    except (OSError, ValueError) as exc:
        raise Disconnected(f"HID read failed: {exc}") from None
    return bytes(data)


def write_report(dev: Any, data: bytes) -> None:
    """Write one output report (``data[0]`` is the report id, 0 for unnumbered reports)."""
    try:
        n = dev.write(data)
    except (OSError, ValueError) as exc:
        raise Disconnected(f"HID write failed: {exc}") from None
    if n is not None and n < 0:
        raise Disconnected("HID write failed")


def close_quietly(dev: Any) -> None:
    if dev is None:
        return
    with contextlib.suppress(Exception):
        dev.close()
