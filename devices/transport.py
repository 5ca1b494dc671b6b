"""Serial transport: any pyserial URL, with errors turned into one-line user errors and a
vanished port turned into :class:`devices.errors.Disconnected` (the device base reconnects).

``/dev/ttyUSB0``, ``COM3``, a pty path, ``loop://``, ``socket://host:port``, ``spy://...``:
everything goes through ``serial.serial_for_url``, so drivers never special-case a port. Only
the URL handlers that reach a device are allowed (:data:`URL_HANDLERS`): a device URL comes
from a config file, and pyserial's others can write files (``spy://?file=``) or pick classes.
"""

from __future__ import annotations

import errno
import os
import urllib.parse

import serial

from devices.errors import (
    PERMISSION_HINT,
    DeviceError,
    DeviceNotFound,
    DeviceOptionError,
    DevicePermissionError,
    Disconnected,
)

URL_HANDLERS = ("loop", "socket", "rfc2217", "hwgrep", "spy")
"""pyserial URL schemes a port may use: a loopback, a TCP or RFC 2217 serial server, a port
found by USB id, and the traffic logger (to stderr only: ``spy://`` without ``file=``)."""


def check_port_url(port: str, owner: str) -> None:
    """Refuse a pyserial URL that is not a way to reach a serial device."""
    scheme, sep, rest = port.partition("://")
    if not sep or "/" in scheme:  # a path (/dev/ttyUSB0, COM3, a pty link)
        return
    if scheme.lower() not in URL_HANDLERS:
        raise DeviceOptionError(f"{owner}: port {port!r}: pyserial URL {scheme}:// is not "
                                f"allowed for a device (allowed: "
                                f"{', '.join(h + '://' for h in URL_HANDLERS)}, or a path)")
    if scheme.lower() != "spy":
        return
    inner, _, query = rest.partition("?")
    if "file" in urllib.parse.parse_qs(query, keep_blank_values=True):  # as pyserial reads it
        raise DeviceOptionError(f"{owner}: port {port!r}: spy:// may log to stderr only (a "
                                "device URL must not write files); drop file=")
    check_port_url(inner, owner)  # what spy wraps must be allowed too


class SerialTransport:
    """A pyserial port opened by URL; :meth:`read_available` waits for the first byte only."""

    def __init__(self, port: str, baudrate: int, *, timeout: float = 0.05,
                 owner: str = "") -> None:
        self.owner = owner or port
        check_port_url(port, self.owner)
        self.port = port
        self.baudrate = baudrate
        self.timeout = timeout
        self.ser: serial.SerialBase | None = None

    def open(self) -> None:
        """Open the port; raise DeviceNotFound / DevicePermissionError / DeviceError."""
        self.close()
        try:
            self.ser = serial.serial_for_url(self.port, baudrate=self.baudrate,
                                             timeout=self.timeout, write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise self._open_error(exc) from None

    def _open_error(self, exc: Exception) -> DeviceError:
        code = getattr(exc, "errno", None)
        text = str(exc)
        if code in (errno.ENOENT, errno.ENODEV, errno.ENXIO) or "No such file" in text:
            return DeviceNotFound(f"{self.owner}: port {self.port} not found "
                                  "(unplugged? `interact devices list` shows the ports)")
        if code in (errno.EACCES, errno.EPERM) or "Permission denied" in text:
            return DevicePermissionError(f"{self.owner}: permission denied on {self.port}: "
                                         + PERMISSION_HINT)
        if code == errno.EBUSY:
            return DeviceError(f"{self.owner}: port {self.port} is busy (another program has it)")
        return DeviceError(f"{self.owner}: cannot open {self.port}: {text}")

    @property
    def is_open(self) -> bool:
        return self.ser is not None and self.ser.is_open

    def _require(self) -> serial.SerialBase:
        if self.ser is None:
            raise Disconnected(f"{self.port} is not open")
        return self.ser

    def read_available(self, max_bytes: int = 65536) -> bytes:
        """Wait up to ``timeout`` for data, then return everything buffered (b'' if none)."""
        ser = self._require()
        try:
            first = ser.read(1)
            if not first:
                self._check_present()
                return b""
            n = ser.in_waiting
            return first + ser.read(min(n, max_bytes)) if n else first
        except (serial.SerialException, OSError) as exc:
            raise Disconnected(f"{self.port}: {exc}") from None

    def read_exactly(self, n: int, timeout: float) -> bytes:
        """Read ``n`` bytes or fewer if ``timeout`` passes (handshakes)."""
        ser = self._require()
        old = ser.timeout
        try:
            ser.timeout = timeout
            return ser.read(n)
        except (serial.SerialException, OSError) as exc:
            raise Disconnected(f"{self.port}: {exc}") from None
        finally:
            if ser.is_open:
                ser.timeout = old

    def read_until(self, terminator: bytes, timeout: float, max_bytes: int = 4096) -> bytes:
        ser = self._require()
        old = ser.timeout
        try:
            ser.timeout = timeout
            return ser.read_until(terminator, max_bytes)
        except (serial.SerialException, OSError) as exc:
            raise Disconnected(f"{self.port}: {exc}") from None
        finally:
            if ser.is_open:
                ser.timeout = old

    def write(self, data: bytes) -> None:
        ser = self._require()
        try:
            ser.write(data)
        except (serial.SerialException, OSError) as exc:
            raise Disconnected(f"{self.port}: {exc}") from None

    def reset_input(self) -> None:
        ser = self._require()
        try:
            ser.reset_input_buffer()
        except (serial.SerialException, OSError) as exc:
            raise Disconnected(f"{self.port}: {exc}") from None

    def _check_present(self) -> None:
        """A timeout with no data: for a device node, check it still exists (USB unplug)."""
        if self.port.startswith("/") and not os.path.exists(self.port):
            raise Disconnected(f"{self.port} vanished")

    def close(self) -> None:
        if self.ser is not None:
            try:
                self.ser.close()
            except (serial.SerialException, OSError):
                pass
            self.ser = None
