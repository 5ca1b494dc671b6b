"""Progress of long work (rendering, sweeps, replays, exports): the one helper every command
uses, so they all look alike.

On a terminal it is a tqdm bar on stderr; when stderr is not a terminal (a log, CI, a pipe)
it prints a plain line every ``every_s`` seconds and one at the end (``render: 120/600
frames (20%), 12.3 s, about 49 s left``); with ``quiet`` it prints nothing. The counts and
the elapsed time stay readable afterwards (``done``, ``elapsed_s``) for a command's summary.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Self, TextIO


class Progress:
    """``with Progress(600, "render", unit="frames") as p: ... p.update()``."""

    def __init__(self, total: int | None, desc: str, *, unit: str = "", quiet: bool = False,
                 stream: TextIO | None = None, every_s: float = 5.0,
                 tty: bool | None = None) -> None:
        self.total = total
        self.desc = desc
        self.unit = unit
        self.done = 0
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet
        self.every_s = every_s
        self._t0 = time.perf_counter()
        self._last_line = self._t0
        self._closed = False
        is_tty = self.stream.isatty() if tty is None else tty
        self._bar: Any = None
        if not quiet and is_tty:
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=desc, unit=f" {unit}" if unit else "it",
                             file=self.stream, leave=True, dynamic_ncols=True)

    @property
    def elapsed_s(self) -> float:
        return time.perf_counter() - self._t0

    def update(self, n: int = 1) -> None:
        """``n`` more items done."""
        self.set(self.done + n)

    def set(self, done: int, note: str = "") -> None:
        """``done`` items done so far (and a short note on a plain line, e.g. a speed)."""
        step, self.done = done - self.done, done
        if self.quiet:
            return
        if self._bar is not None:
            if note:
                self._bar.set_postfix_str(note, refresh=False)
            self._bar.update(step)
            return
        now = time.perf_counter()
        if now - self._last_line >= self.every_s:
            self._last_line = now
            self._line(note)

    def _line(self, note: str = "", final: bool = False) -> None:
        unit = f" {self.unit}" if self.unit else ""
        text = f"{self.desc}: {self.done}"
        if self.total:
            text += f"/{self.total}{unit} ({100 * self.done / self.total:.0f}%)"
        else:
            text += unit
        elapsed = self.elapsed_s
        text += f", {elapsed:.1f} s"
        if self.total and 0 < self.done < self.total and not final:
            text += f", about {elapsed * (self.total - self.done) / self.done:.0f} s left"
        if note:
            text += f", {note}"
        print(text, file=self.stream, flush=True)

    def close(self, note: str = "", done: int | None = None) -> None:
        """The last line (or the finished bar), at ``done`` if given; idempotent."""
        if self._closed:
            return
        self._closed = True
        if done is not None:
            step, self.done = done - self.done, done
            if self._bar is not None and not self.quiet:
                self._bar.update(step)
        if self.quiet:
            return
        if self._bar is not None:
            if note:
                self._bar.set_postfix_str(note, refresh=False)
            self._bar.close()
        else:
            self._line(note, final=True)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
