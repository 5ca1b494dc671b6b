"""What is plugged in: serial ports, HID devices and USB devices, each with the driver URL
that fits it when a driver declares its USB ids (``USB_IDS``, collected here, as liquidctl's
drivers own their ids). Also the source of ``configs/udev/70-interact.rules``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

from devices.errors import DeviceError


@dataclass(frozen=True)
class KnownDevice:
    vid: int
    pid: int | None  # None: every product of this vendor
    name: str
    scheme: str
    bus: str  # "serial", "hid" or "usb": how the driver talks to it
    url: str | None = None  # the URL when it is not SCHEME://(port | serial | index)


@functools.cache
def known_devices() -> tuple[KnownDevice, ...]:
    """Every USB id a driver declares (its ``USB_IDS``), the drivers in the registry's order;
    a driver whose library is missing is passed over."""
    from devices.registry import driver_class, schemes

    out: list[KnownDevice] = []
    for scheme in schemes():
        try:
            cls = driver_class(scheme)
        except DeviceError:
            continue
        out += [KnownDevice(u.vid, u.pid, u.name, scheme, cls.BUS, u.url) for u in cls.USB_IDS]
    return tuple(out)


def known(vid: int | None, pid: int | None) -> KnownDevice | None:
    if vid is None or pid is None:
        return None
    return (next((d for d in known_devices() if (d.vid, d.pid) == (vid, pid)), None)
            or next((d for d in known_devices() if (d.vid, d.pid) == (vid, None)), None))


def serial_ports() -> list[dict[str, Any]]:
    """``serial.tools.list_ports``: device, vid, pid, serial number, description, url."""
    from serial.tools import list_ports

    out = []
    for p in sorted(list_ports.comports(), key=lambda p: p.device):
        k = known(p.vid, p.pid)
        out.append({"device": p.device, "vid": p.vid, "pid": p.pid,
                    "serial_number": p.serial_number, "description": p.description,
                    "known_as": k.name if k else None,
                    "url": (k.url or f"{k.scheme}://{p.device}") if k and k.bus == "serial"
                    else None})
    return out


def hid_devices() -> tuple[list[dict[str, Any]], str | None]:
    """``hid.enumerate()`` entries (one per interface); second item: why none could be listed."""
    try:
        import hid
    except ImportError as exc:  # the hidapi wheel without its shared library
        return [], f"hidapi unavailable: {exc}"
    out = []
    try:
        entries = hid.enumerate()
    except Exception as exc:  # noqa: BLE001 - platform backends raise various errors
        return [], f"hid.enumerate failed: {exc}"
    for d in entries:
        k = known(d.get("vendor_id"), d.get("product_id"))
        sn = d.get("serial_number") or ""
        out.append({"path": (d.get("path") or b"").decode("utf-8", "replace"),
                    "vid": d.get("vendor_id"), "pid": d.get("product_id"),
                    "serial_number": sn or None, "product": d.get("product_string"),
                    "manufacturer": d.get("manufacturer_string"),
                    "usage_page": d.get("usage_page"), "usage": d.get("usage"),
                    "known_as": k.name if k else None,
                    "url": f"{k.scheme}://{sn}" if k and k.bus == "hid" else None})
    return out, None


def usb_devices() -> tuple[list[dict[str, Any]], str | None]:
    """pyusb devices through the ``libusb-package`` backend (no system libusb needed)."""
    try:
        import libusb_package
        import usb.core
    except ImportError as exc:
        return [], f"pyusb/libusb-package unavailable: {exc}"
    backend = libusb_package.get_libusb1_backend()
    if backend is None:
        return [], "no libusb backend"
    try:
        found = list(usb.core.find(find_all=True, backend=backend))
    except usb.core.USBError as exc:
        return [], f"USB enumeration failed: {exc}"
    out = []
    by_id: dict[tuple[int, int], int] = {}
    for d in found:
        k = known(d.idVendor, d.idProduct)
        index = by_id.get((d.idVendor, d.idProduct), 0)
        by_id[(d.idVendor, d.idProduct)] = index + 1
        out.append({"bus": d.bus, "address": d.address, "vid": d.idVendor, "pid": d.idProduct,
                    "known_as": k.name if k else None,
                    "url": f"{k.scheme}://{index}" if k and k.bus == "usb" else None})
    return out, None


def udev_rules() -> str:
    """The text of ``configs/udev/70-interact.rules`` for every known USB id."""
    lines = [
        "# udev rules for the devices the interact testbed drives (generated from",
        "# the drivers' USB_IDS; regenerate with `interact devices udev`).",
        "# Install: sudo cp configs/udev/70-interact.rules /etc/udev/rules.d/ &&",
        "#          sudo udevadm control --reload && sudo udevadm trigger",
        "# Serial ports (ttyUSB*/ttyACM*) also need your user in the 'dialout' group:",
        "#          sudo usermod -aG dialout $USER   (then log in again)",
        "",
    ]
    for d in known_devices():
        ids = f'ATTRS{{idVendor}}=="{d.vid:04x}"'
        if d.pid is not None:
            ids += f', ATTRS{{idProduct}}=="{d.pid:04x}"'
        lines.append(f"# {d.name} ({d.scheme}://)")
        lines.append(f'SUBSYSTEM=="usb", {ids}, TAG+="uaccess", MODE="0660", GROUP="plugdev"')
        if d.bus == "hid":
            lines.append(f'KERNEL=="hidraw*", {ids}, TAG+="uaccess", MODE="0660", '
                         'GROUP="plugdev"')
        if d.bus == "serial":  # ModemManager probing the port breaks handshakes: keep it off
            lines.append(f'SUBSYSTEM=="tty", {ids}, TAG+="uaccess", MODE="0660", '
                         'GROUP="dialout", ENV{ID_MM_DEVICE_IGNORE}="1"')
    return "\n".join(lines) + "\n"
