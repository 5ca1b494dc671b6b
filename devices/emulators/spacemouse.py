"""A SpaceMouse behind the fake hidapi, replaying a capture of HID input reports.

Capture file: one report per line in hex (``01 12 00 00 00 f8 00`` or ``0112000000f800``),
report id first, as hidapi returns it. Blank lines and ``#`` comments are skipped; a line
``# device 256f:c635`` says which model recorded it (default: a SpaceMouse Compact), so the
driver picks the same report layout as for the real device. The reports are handed out at
``rate_hz`` (a SpaceMouse sends about every 8 ms while the cap is moved); after the last one
the device stays silent, as a cap at rest does.
"""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path

from common.paths import MiB, read_bounded
from devices.emulators.hidfake import FakeHidApi, FakeHidInterface
from devices.errors import DeviceOptionError

DEFAULT_IDS = (0x256F, 0xC635)  # SpaceMouse Compact
MAX_CAPTURE_BYTES = 64 * MiB  # a capture line is ~20 bytes: hours of reports
_DEVICE_LINE = re.compile(r"^#\s*device\s+([0-9a-fA-F]{4}):([0-9a-fA-F]{4})\s*$")


def load_capture(path: str | Path) -> tuple[tuple[int, int], list[bytes]]:
    """(vendor id, product id) and the reports of a capture file; errors name file:line."""
    p = Path(path)
    try:
        lines = read_bounded(p, MAX_CAPTURE_BYTES).decode("utf-8").splitlines()
    except OSError as exc:
        raise DeviceOptionError(f"{p}: cannot read the capture file: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise DeviceOptionError(f"{p}: not a capture file (not UTF-8 text)") from None
    ids = DEFAULT_IDS
    reports = []
    for n, line in enumerate(lines, 1):
        text = line.strip()
        m = _DEVICE_LINE.match(text)
        if m:
            ids = (int(m.group(1), 16), int(m.group(2), 16))
            continue
        if not text or text.startswith("#"):
            continue
        hexdigits = re.sub(r"[\s,:]", "", text)
        try:
            report = bytes.fromhex(hexdigits)
        except ValueError:
            raise DeviceOptionError(f"{p}:{n}: not a hex report: {text[:40]!r}") from None
        if not report:
            continue
        reports.append(report)
    if not reports:
        raise DeviceOptionError(f"{p}: the capture holds no reports")
    return ids, reports


class SpaceMouseReplay(FakeHidInterface):
    """The multi-axis interface of a SpaceMouse, playing back ``reports``."""

    def __init__(self, reports: list[bytes], ids: tuple[int, int] = DEFAULT_IDS,
                 rate_hz: float = 125.0, serial: str = "EMULATED", path: bytes = b"emu-sm:0",
                 usage_page: int = 0x01, usage: int = 0x08, interface_number: int = 0) -> None:
        super().__init__(vendor_id=ids[0], product_id=ids[1], path=path, serial=serial,
                         product="SpaceMouse (capture replay)", manufacturer="3Dconnexion",
                         usage_page=usage_page, usage=usage, interface_number=interface_number)
        self.reports = list(reports)
        self.period = 1.0 / rate_hz
        self.sent = 0
        self._next_t = 0.0
        self._wake = threading.Event()

    def on_open(self) -> None:
        self._next_t = time.monotonic()

    def next_report(self, timeout_s: float) -> bytes | None:
        if self.sent >= len(self.reports):
            self._wake.wait(timeout_s)  # silent once played out
            return None
        wait = self._next_t - time.monotonic()
        if wait > timeout_s:
            self._wake.wait(timeout_s)
            return None
        if wait > 0:
            time.sleep(wait)
        report = self.reports[self.sent]
        self.sent += 1
        self._next_t = max(self._next_t + self.period, time.monotonic() - self.period)
        return report


def capture_api(path: str | Path, rate_hz: float = 125.0) -> FakeHidApi:
    """A fake hidapi module with one SpaceMouse replaying the capture at ``path``."""
    ids, reports = load_capture(path)
    return FakeHidApi([SpaceMouseReplay(reports, ids, rate_hz)])
