"""What is plugged in: serial ports, HID devices and USB devices, each with the driver URL
that fits it when its USB ids are known. Also the source of ``configs/udev/70-interact.rules``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class KnownDevice:
    vid: int
    pid: int
    name: str
    scheme: str
    bus: str  # "serial", "hid" or "usb": how the driver talks to it


_SPACEMOUSE = [
    (0x046D, 0xC626, "3Dconnexion SpaceNavigator"), (0x046D, 0xC627, "3Dconnexion SpaceExplorer"),
    (0x046D, 0xC628, "3Dconnexion SpaceNavigator for Notebooks"),
    (0x046D, 0xC629, "3Dconnexion SpacePilot Pro"), (0x046D, 0xC62B, "3Dconnexion SpaceMouse Pro"),
    (0x046D, 0xC603, "3Dconnexion SpaceMouse (old)"), (0x046D, 0xC605, "3Dconnexion CADMan"),
    (0x046D, 0xC606, "3Dconnexion SpaceMouse Classic"),
    (0x046D, 0xC621, "3Dconnexion SpaceBall 5000"), (0x046D, 0xC623, "3Dconnexion SpaceTraveler"),
    (0x046D, 0xC625, "3Dconnexion SpacePilot"),
    (0x256F, 0xC62E, "3Dconnexion SpaceMouse Wireless (cable)"),
    (0x256F, 0xC62F, "3Dconnexion SpaceMouse Wireless (receiver)"),
    (0x256F, 0xC631, "3Dconnexion SpaceMouse Pro Wireless (cable)"),
    (0x256F, 0xC632, "3Dconnexion SpaceMouse Pro Wireless (receiver)"),
    (0x256F, 0xC633, "3Dconnexion SpaceMouse Enterprise"),
    (0x256F, 0xC635, "3Dconnexion SpaceMouse Compact"),
    (0x256F, 0xC636, "3Dconnexion SpaceMouse Module"),
    (0x256F, 0xC638, "3Dconnexion SpaceMouse Bluetooth"),
    (0x256F, 0xC63A, "3Dconnexion SpaceMouse Wireless BT"),
    (0x256F, 0xC652, "3Dconnexion Universal Receiver"),
]

KNOWN_DEVICES: tuple[KnownDevice, ...] = tuple(
    [KnownDevice(v, p, n, "spacemouse", "hid") for v, p, n in _SPACEMOUSE] + [
        KnownDevice(0x08F7, 0x0010, "Vernier Go Direct (e.g. GDX-FOR)", "godirect", "hid"),
        KnownDevice(0x0403, 0xCB48, "Novint Falcon", "falcon", "usb"),
        KnownDevice(0x04D8, 0x000A, "OptoForce DAQ", "optoforce", "serial"),
    ])
_BY_ID = {(d.vid, d.pid): d for d in KNOWN_DEVICES}


def known(vid: int | None, pid: int | None) -> KnownDevice | None:
    return _BY_ID.get((vid, pid)) if vid is not None and pid is not None else None


def serial_ports() -> list[dict[str, Any]]:
    """``serial.tools.list_ports``: device, vid, pid, serial number, description, url."""
    from serial.tools import list_ports

    out = []
    for p in sorted(list_ports.comports(), key=lambda p: p.device):
        k = known(p.vid, p.pid)
        out.append({"device": p.device, "vid": p.vid, "pid": p.pid,
                    "serial_number": p.serial_number, "description": p.description,
                    "known_as": k.name if k else None,
                    "url": f"{k.scheme}://{p.device}" if k and k.bus == "serial" else None})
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
        "# devices/discovery.py KNOWN_DEVICES; regenerate with `interact devices udev`).",
        "# Install: sudo cp configs/udev/70-interact.rules /etc/udev/rules.d/ &&",
        "#          sudo udevadm control --reload && sudo udevadm trigger",
        "# Serial ports (ttyUSB*/ttyACM*) also need your user in the 'dialout' group:",
        "#          sudo usermod -aG dialout $USER   (then log in again)",
        "",
    ]
    for d in KNOWN_DEVICES:
        ids = f'ATTRS{{idVendor}}=="{d.vid:04x}", ATTRS{{idProduct}}=="{d.pid:04x}"'
        lines.append(f"# {d.name} ({d.scheme}://)")
        lines.append(f'SUBSYSTEM=="usb", {ids}, TAG+="uaccess", MODE="0660", GROUP="plugdev"')
        if d.bus == "hid":
            lines.append(f'KERNEL=="hidraw*", {ids}, TAG+="uaccess", MODE="0660", '
                         'GROUP="plugdev"')
        if d.bus == "serial":
            lines.append(f'SUBSYSTEM=="tty", {ids}, TAG+="uaccess", MODE="0660", '
                         'GROUP="dialout"')
    return "\n".join(lines) + "\n"
