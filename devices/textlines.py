"""Splitting a byte stream into lines for ASCII protocols, with the same counting rules as
binary frames: a malformed line is one resync, except lines before the first good one after
a (re)connect (the tail of an echo or a line joined halfway)."""

from __future__ import annotations

from devices.base import Counters

MAX_LINE = 4096


class LineFormat:
    """A protocol of text lines, as a driver declares it (``DECODER = TEXT_LINES``)."""

    def decoder(self, counters: Counters) -> LineSplitter:
        return LineSplitter(counters)


TEXT_LINES = LineFormat()


class LineSplitter:
    def __init__(self, counters: Counters, terminator: bytes = b"\n") -> None:
        self.counters = counters
        self.terminator = terminator
        self._tail = b""
        self._synced = False

    def feed(self, data: bytes) -> list[bytes]:
        """Complete lines (terminator and a trailing CR removed, blank lines dropped)."""
        buf = self._tail + data if self._tail else data
        parts = buf.split(self.terminator)
        self._tail = parts.pop()
        if len(self._tail) > MAX_LINE:  # no terminator for too long: garbage
            self._tail = b""
            self.count_bad(1, None)
        return [p[:-1] if p.endswith(b"\r") else p for p in parts if p.strip(b"\r")]

    def count_bad(self, n_bad: int, first_ok: int | None) -> None:
        """Record ``n_bad`` malformed lines; ``first_ok`` is the index of the first good one
        in this batch (None if none): bad lines before it, while unsynced, are not counted."""
        if not self._synced:
            if first_ok is None:
                return
            n_bad -= first_ok
            self._synced = True
        self.counters.resyncs += max(0, n_bad)
