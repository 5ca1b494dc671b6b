"""Finding fixed-length binary frames in a byte stream, fast, with resynchronisation.

Protocols like Bota's (``AA`` + 36 bytes), Robotiq's (``20 4E`` + 14) and OptoForce's
(``AA 07 08 10`` + 18) are a header, a fixed length and a check. :class:`FrameDecoder` keeps
the tail of the previous read and, per read, finds every header, checks every candidate at
once with a vectorised check over an ``(N, L)`` array, and keeps the good frames that do not
overlap, earliest first. That is what the byte-wise rule "find the header, read L bytes,
check; on failure drop one byte and search again" yields, at numpy speed; where two good
candidates overlap (a weak check passing by chance), the one followed by another good frame
wins.

Counting (``counters.checksum_errors`` / ``counters.resyncs``): the bytes skipped between two
good frames form one run. A run whose length is a whole number k of frame lengths and with
the header byte at every frame boundary is k frames that failed the check; any other run is
one resync (garbage, a truncated frame, noise). Bytes before the first good frame (after
creation or :meth:`reset`, e.g. the tail of a handshake reply) are skipped without counting:
a stream joined mid-frame is not an error.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from devices.base import Counters


@dataclass(frozen=True)
class FrameFormat:
    """A protocol's frames, as a driver declares them (``DECODER = FrameFormat(...)``)."""

    header: bytes
    length: int
    check: Callable[[np.ndarray], np.ndarray]  # (N, length) uint8 -> (N,) bool

    def decoder(self, counters: Counters) -> FrameDecoder:
        return FrameDecoder(self.header, self.length, self.check, counters)


class FrameDecoder:
    """Split a stream into good frames of ``length`` bytes starting with ``header``."""

    def __init__(self, header: bytes, length: int,
                 check: Callable[[np.ndarray], np.ndarray], counters: Counters) -> None:
        if not header or length <= len(header):
            raise ValueError("need a header shorter than the frame")
        self.header = np.frombuffer(header, np.uint8)
        self.length = length
        self.check = check
        self.counters = counters
        self._tail = b""
        self._gap_len = 0
        self._gap_whole = True  # so far every frame-length boundary of the gap had a header
        self._synced = False
        self._offsets = np.arange(length)

    def reset(self) -> None:
        """Forget partial data (after a reconnect)."""
        self._tail = b""
        self._gap_len = 0
        self._gap_whole = True
        self._synced = False

    def feed(self, data: bytes) -> np.ndarray:
        """Append ``data``; return the complete good frames as an (N, length) uint8 array."""
        buf = self._tail + data if self._tail else data
        arr = np.frombuffer(buf, np.uint8)
        n, L = arr.size, self.length
        h = self.header
        last = n - L  # last start of a complete candidate
        if last >= 0:
            mask = arr[: last + 1] == h[0]
            for j in range(1, h.size):
                mask &= arr[j: last + 1 + j] == h[j]
            cand = np.flatnonzero(mask)
        else:
            cand = np.empty(0, np.intp)
        if cand.size:
            frames = arr[cand[:, None] + self._offsets]
            ok = self.check(frames)
            good = cand[ok]
            frames = frames[ok]
            if good.size > 1 and np.any(np.diff(good) < L):
                keep = self._non_overlapping(good)
                good, frames = good[keep], frames[keep]
        else:
            good = cand
            frames = np.empty((0, L), np.uint8)

        pos = 0
        if good.size:
            ends = good + L
            prev_ends = np.concatenate(([0], ends[:-1]))
            gaps = good - prev_ends
            if gaps[0] == 0 and self._gap_len:
                self._close_gap()  # a gap carried over from the previous read ends here
            for k in np.flatnonzero(gaps):
                self._extend_gap(arr, int(prev_ends[k]), int(good[k]))
                self._synced = self._synced or k > 0  # a good frame precedes this run
                self._close_gap()
            self._synced = True
            pos = int(ends[-1])
        # keep the bytes that could still start a frame (from the first header byte that
        # has no complete frame behind it yet); everything before it is skipped
        start = max(pos, last + 1)
        rest = np.flatnonzero(arr[start:] == h[0])
        keep_from = start + int(rest[0]) if rest.size else n
        if keep_from > pos:
            self._extend_gap(arr, pos, keep_from)
        self._tail = bytes(buf[keep_from:])
        self.counters.frames += good.size
        return frames

    def _non_overlapping(self, good: np.ndarray) -> np.ndarray:
        """Pick non-overlapping frames, earliest first; but when a good frame overlaps a
        later one and only the later one is followed by another good frame, take the later
        (a truncated frame whose cut happens to leave a valid check, e.g. with a 16-bit sum)."""
        keep = np.zeros(good.size, bool)
        pos = good.tolist()
        present = set(pos)
        L = self.length
        nxt = -1
        for i, p in enumerate(pos):
            if p < nxt:
                continue
            j = i
            if p + L not in present:
                k = i + 1
                while k < len(pos) and pos[k] < p + L:
                    if pos[k] + L in present:
                        j = k
                        break
                    k += 1
            keep[j] = True
            nxt = pos[j] + L
        return keep

    def _extend_gap(self, arr: np.ndarray, a: int, b: int) -> None:
        if b <= a:
            return
        if self._gap_whole:
            first = a + (-self._gap_len) % self.length
            if first < b and not np.all(arr[first:b:self.length] == self.header[0]):
                self._gap_whole = False
        self._gap_len += b - a

    def _close_gap(self) -> None:
        """End the current skipped run: a good frame follows it."""
        g = self._gap_len
        if g and self._synced:
            if self._gap_whole and g % self.length == 0:
                self.counters.checksum_errors += g // self.length
            else:
                self.counters.resyncs += 1
        self._gap_len = 0
        self._gap_whole = True
        self._synced = True
