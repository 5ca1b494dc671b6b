"""Any board that prints one line per sample: ``line://PORT?pattern=REGEX`` or ``?columns=``.

HX711 sketches (``HX711 reading: 1234``), Arduino ``Serial.println(a + "," + b)``, Hapkit
(``Prm <pos> <vel> <acc> <btn>``): configure either

- ``pattern``: a regular expression with named groups, e.g.
  ``pattern=HX711 reading: (?P<fz>-?\\d+)``; or
- ``columns``: names of the fields of a separated line, e.g. ``columns=fx,fy,fz`` (``_`` skips a
  field; ``sep`` is the separator, ``ws`` = any whitespace).

Names ``fx fy fz tx ty tz`` become the wrench (missing ones are 0); ``t`` becomes the device
timestamp (times ``t_scale``); any other name goes into ``extras`` (as a number when it parses).
Use the common ``scale``/``offset`` options (or a device file) to turn counts into N, and
``tare=start`` to zero a load cell. A line that does not match counts as one resync.
Optionally ``init`` is sent after opening (``\\n`` escapes allowed) and ``expect`` is waited for.
"""

from __future__ import annotations

import re

import numpy as np

from devices.base import DeviceSpec, Option
from devices.errors import DeviceOptionError, HandshakeError
from devices.samples import Sample
from devices.serialdevice import SerialDevice
from devices.textlines import TEXT_LINES
from devices.transport import SerialTransport

WRENCH = ("fx", "fy", "fz", "tx", "ty", "tz")


def _unescape(text: str) -> bytes:
    return text.encode("latin-1").decode("unicode_escape").encode("latin-1")


def _number(v: bytes) -> float | str:
    try:
        return float(v)
    except ValueError:
        return v.decode("utf-8", "replace")


class LineDevice(SerialDevice):
    scheme = "line"
    kind = "force"
    description = "line-per-sample boards (HX711, Arduino, Hapkit): regex groups or CSV columns"
    BAUD = 115200
    DECODER = TEXT_LINES
    OPTIONS = (
        Option("pattern", str, "", "regex with named groups (fx..tz, t, others -> extras)"),
        Option("columns", str, "", "field names of a separated line (default fx,fy,fz)"),
        Option("sep", str, ",", "column separator; 'ws' = whitespace"),
        Option("t_scale", float, 1.0, "device time unit in seconds (0.001 for ms)"),
        Option("init", str, "", "text sent after opening (escapes allowed)"),
        Option("expect", str, "", "text to wait for after init (handshake)"),
        Option("timeout", float, 2.0, "seconds to wait for expect", min=0.01),
    )
    SPEC = DeviceSpec()

    def __init__(self, target: str = "", **kw) -> None:
        super().__init__(target, **kw)
        o = self.options
        if o["pattern"] and o["columns"]:
            raise DeviceOptionError(f"{self.url}: give pattern or columns, not both")
        self.regex: re.Pattern[bytes] | None = None
        if o["pattern"]:
            try:
                self.regex = re.compile(o["pattern"].encode())
            except re.error as exc:
                raise DeviceOptionError(f"{self.url}: pattern: {exc}") from None
            names = list(self.regex.groupindex)
            if not names:
                raise DeviceOptionError(f"{self.url}: pattern has no named groups "
                                        "(e.g. (?P<fz>-?\\d+))")
        else:
            names = [c.strip() for c in (o["columns"] or "fx,fy,fz").split(",")]
            if not all(names):
                raise DeviceOptionError(f"{self.url}: columns={o['columns']!r}: empty name")
        self.names = names
        self._sep = None if o["sep"] == "ws" else _unescape(o["sep"])
        self._wrench_cols = [(names.index(k), j) for j, k in enumerate(WRENCH) if k in names]
        self._t_col = names.index("t") if "t" in names else None
        self._extra_cols = [(i, n) for i, n in enumerate(names)
                            if n not in WRENCH and n not in ("t", "_")]
        self._numeric = [i for i, n in enumerate(names) if n in WRENCH or n == "t"]

    def _handshake(self, transport: SerialTransport) -> None:
        o = self.options
        if o["init"]:
            transport.write(_unescape(o["init"]))
        if o["expect"]:
            want = _unescape(o["expect"])
            got = transport.read_until(want, o["timeout"], max_bytes=1 << 20)
            if not got.endswith(want):
                raise HandshakeError(f"{self.url}: did not see {o['expect']!r} within "
                                     f"{o['timeout']:g} s (got {got[-40:]!r})")
        self.info.model = "line-per-sample board"

    def _fields(self, lines: list[bytes]) -> tuple[list[list[bytes]], list[int]]:
        """The fields of each well-formed line and its index."""
        out, idx = [], []
        n = len(self.names)
        if self.regex is not None:
            for i, ln in enumerate(lines):
                m = self.regex.search(ln)
                if m is not None:
                    out.append([m.group(k) or b"" for k in self.names])
                    idx.append(i)
        else:
            for i, ln in enumerate(lines):
                parts = ln.split(self._sep)
                if len(parts) == n:
                    out.append([p.strip() for p in parts])
                    idx.append(i)
        return out, idx


    def _decode(self, data: bytes, t_arrival_ns: int) -> list[Sample]:
        lines = self.decoder.feed(data)
        if not lines:
            return []
        fields, idx = self._fields(lines)
        nums = np.full((len(fields), len(self.names)), np.nan)
        ok = np.zeros(len(fields), bool)
        cols = self._numeric
        if fields and cols:
            try:
                nums[:, cols] = np.array([[f[c] for c in cols] for f in fields]).astype(float)
                ok[:] = True
            except ValueError:
                for r, f in enumerate(fields):
                    try:
                        nums[r, cols] = [float(f[c]) for c in cols]
                        ok[r] = True
                    except ValueError:
                        pass
        elif fields:
            ok[:] = True
        good = np.flatnonzero(ok)
        self.decoder.count_bad(len(lines) - good.size,
                             first_ok=idx[int(good[0])] if good.size else None)
        if not good.size:
            return []
        self.counters.frames += good.size
        nums = nums[good]
        raw = np.zeros((good.size, 6))
        for c, j in self._wrench_cols:
            raw[:, j] = nums[:, c]
        t_dev = nums[:, self._t_col] * self.options["t_scale"] if self._t_col is not None \
            else None
        extras = None
        if self._extra_cols:
            extras = [{name: _number(fields[r][c]) for c, name in self._extra_cols}
                      for r in good.tolist()]
        return self.force_samples(raw, t_arrival_ns, t_device=t_dev, extras=extras)
