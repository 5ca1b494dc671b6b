"""A line-per-sample board: HX711 (``HX711 reading: n``), CSV wrench, or Hapkit (``Prm ...``)."""

from __future__ import annotations

import math
import urllib.parse

from devices.emulators.base import PtyEmulator, num

FORMATS = ("csv", "hx711", "hapkit")
# the line:// options that read each format
URL_OPTIONS = {
    "csv": "columns=fx,fy,fz",
    "hx711": "pattern=HX711 reading: (?P<fz>-?\\d+)",
    "hapkit": "pattern=Prm (?P<pos>\\S+) (?P<vel>\\S+) (?P<acc>\\S+) (?P<btn>\\d)&sep=ws",
}


class LineEmulator(PtyEmulator):
    name = "line"
    SUPPORTED_FAULTS = ("garbage", "truncate", "range")

    def __init__(self, link: str | None = None, *, format: str = "csv",  # noqa: A002
                 counts_per_n: float = 1000.0, **kw) -> None:
        if format not in FORMATS:
            raise ValueError(f"line emulator format must be one of {', '.join(FORMATS)}")
        kw.setdefault("rate_hz", 80.0)
        super().__init__(link, **kw)
        self.format = format
        self.cpn = counts_per_n

    def driver_query(self) -> str:
        q = "&".join(f"{k}={urllib.parse.quote(v, safe='')}" for k, v in
                     (p.split("=", 1) for p in URL_OPTIONS[self.format].split("&")))
        if self.format == "hx711":
            q += f"&scale={num(1 / self.cpn)}"
        return q

    def on_boot(self) -> None:
        self.streaming = True  # these boards print from power-up

    def on_input(self, data: bytes) -> None:
        """Boards of this kind ignore input."""

    def text(self, i: int, t: float, big: bool = False) -> str:
        v = self.signal(i, t)
        if self.format == "hx711":
            n = round(v[2] * self.cpn) if not big else 10**12
            return f"HX711 reading: {n}"
        if self.format == "hapkit":
            pos = 0.02 * math.sin(t) if not big else 1e9
            return f"Prm {pos:.5f} {0.02 * math.cos(t):.5f} {-0.02 * math.sin(t):.5f} {i % 2}"
        f = list(v[:3]) if not big else [v[0], v[1], 1e9]
        return ",".join(f"{x:.4f}" for x in f)

    def encode(self, i: int, t: float) -> bytes:
        return (self.text(i, t) + "\r\n").encode()

    def encode_fault(self, kind: str, i: int, t: float) -> bytes:
        if kind == "truncate":
            text = self.text(i, t)
            cut = max(1, text.rfind(" " if self.format != "csv" else ","))
            return (text[: self.rng.randint(1, cut)] + "\r\n").encode()
        return (self.text(i, t, big=True) + "\r\n").encode()

    def garbage(self) -> bytes:
        raw = super().garbage()
        return raw.replace(b"\r", b"?").replace(b"\n", b"?") + b"\r\n"
