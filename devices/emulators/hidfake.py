"""A fake hidapi module for emulated HID devices, below the driver (the way liquidctl's
``MockHidapiDevice`` works): the driver calls ``enumerate`` and ``device().open_path/read/
write/close`` on it exactly as on the ``hid`` module of the PyPI package ``hidapi``.

An emulated device is one or more :class:`FakeHidInterface` objects (a receiver exposes
several). Subclasses answer what the driver writes (:meth:`on_write`) and produce input
reports (:meth:`next_report`, which may block up to its timeout like ``hid_read_timeout``).
:meth:`FakeHidInterface.unplug` makes reads and writes fail and the interface vanish from
``enumerate``, as a pulled cable does; :meth:`plug` brings it back, freshly powered up.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterable
from typing import Any


class FakeHidInterface:
    """One HID interface: its enumerate record and its report traffic.

    The default :meth:`next_report` hands out what was queued with :meth:`push`.
    """

    def __init__(self, *, vendor_id: int, product_id: int, path: bytes, serial: str = "",
                 product: str = "", manufacturer: str = "", usage_page: int = 0,
                 usage: int = 0, interface_number: int = 0) -> None:
        self.info: dict[str, Any] = {
            "path": path, "vendor_id": vendor_id, "product_id": product_id,
            "serial_number": serial, "release_number": 0x0100,
            "manufacturer_string": manufacturer, "product_string": product,
            "usage_page": usage_page, "usage": usage, "interface_number": interface_number,
        }
        self.plugged = True
        self.is_open = False
        self.opens = 0
        self.written: list[bytes] = []
        self._reports: queue.Queue[bytes] = queue.Queue()
        self.lock = threading.Lock()

    # --- behaviour hooks -------------------------------------------------------------
    def on_open(self) -> None:
        """The host opened the interface."""

    def on_close(self) -> None:
        """The host closed it."""

    def on_write(self, data: bytes) -> None:
        """An output report from the host (``data[0]`` = report id)."""

    def next_report(self, timeout_s: float) -> bytes | None:
        """The next input report, waiting up to ``timeout_s``; None on timeout."""
        try:
            return self._reports.get(timeout=max(timeout_s, 0.0))
        except queue.Empty:
            return None

    # --- helpers -----------------------------------------------------------------------
    def push(self, report: bytes) -> None:
        self._reports.put(bytes(report))

    def clear(self) -> None:
        while True:
            try:
                self._reports.get_nowait()
            except queue.Empty:
                return

    def unplug(self) -> None:
        self.plugged = False

    def plug(self) -> None:
        self.clear()
        self.plugged = True


class FakeHidDevice:
    """What ``hid.device()`` returns: a handle that opens one fake interface by path."""

    def __init__(self, api: FakeHidApi) -> None:
        self._api = api
        self._iface: FakeHidInterface | None = None

    def open_path(self, path: bytes | str) -> None:
        p = path.encode() if isinstance(path, str) else bytes(path)
        for iface in self._api.interfaces:
            if iface.plugged and iface.info["path"] == p:
                self._iface = iface
                iface.is_open = True
                iface.opens += 1
                iface.on_open()
                return
        raise OSError("open failed")

    def open(self, vendor_id: int = 0, product_id: int = 0, serial_number: str | None = None
             ) -> None:
        for info in self._api.enumerate(vendor_id, product_id):
            if serial_number is None or info["serial_number"] == serial_number:
                self.open_path(info["path"])
                return
        raise OSError("open failed")

    def _live(self, what: str) -> FakeHidInterface:
        iface = self._iface
        if iface is None or not iface.plugged or not iface.is_open:
            raise OSError(f"{what} error")
        return iface

    def read(self, max_length: int, timeout_ms: int = 0) -> list[int]:
        iface = self._live("read")
        report = iface.next_report(timeout_ms / 1000.0 if timeout_ms > 0 else 1.0)
        if not iface.plugged:
            raise OSError("read error")
        return list(report[:max_length]) if report else []

    def write(self, buff: Iterable[int] | bytes) -> int:
        iface = self._live("write")
        data = bytes(buff)
        with iface.lock:
            iface.written.append(data)
        iface.on_write(data)
        return len(data)

    def close(self) -> None:
        if self._iface is not None and self._iface.is_open:
            self._iface.is_open = False
            self._iface.on_close()
        self._iface = None

    def set_nonblocking(self, value: int) -> int:
        return 0

    def get_serial_number_string(self) -> str:
        return self._live("get serial").info["serial_number"]

    def get_product_string(self) -> str:
        return self._live("get product").info["product_string"]

    def get_manufacturer_string(self) -> str:
        return self._live("get manufacturer").info["manufacturer_string"]

    def error(self) -> str:
        return ""


class FakeHidApi:
    """Stands in for the ``hid`` module: ``enumerate()`` and ``device()``."""

    def __init__(self, interfaces: Iterable[FakeHidInterface]) -> None:
        self.interfaces = list(interfaces)

    def enumerate(self, vendor_id: int = 0, product_id: int = 0) -> list[dict[str, Any]]:
        return [dict(i.info) for i in self.interfaces
                if i.plugged and vendor_id in (0, i.info["vendor_id"])
                and product_id in (0, i.info["product_id"])]

    def device(self) -> FakeHidDevice:
        return FakeHidDevice(self)
