"""common.progress: plain periodic lines when not a terminal, a tqdm bar on one, nothing
when quiet."""

from __future__ import annotations

import io

from common.progress import Progress


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plain_lines_when_not_a_terminal():
    out = io.StringIO()
    with Progress(4, "render", unit="frames", stream=out, every_s=0.0) as p:
        for _ in range(4):
            p.update()
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("render: 1/4 frames (25%), ") and "s left" in lines[0]
    assert lines[-1].startswith("render: 4/4 frames (100%), ")
    assert len(lines) == 5  # one per update (every_s=0) and the closing one
    assert p.done == 4


def test_lines_are_periodic_not_per_item():
    out = io.StringIO()
    with Progress(1000, "export", stream=out, every_s=3600.0) as p:
        for _ in range(1000):
            p.update()
    assert out.getvalue().splitlines() == [out.getvalue().splitlines()[-1]]  # only the end


def test_a_bar_on_a_terminal_and_silence_when_quiet():
    tty = Tty()
    with Progress(10, "replay", unit="ticks", stream=tty) as p:
        p.set(10, note="12.5x real time")
    assert "replay" in tty.getvalue() and "10/10" in tty.getvalue()
    quiet = Tty()
    with Progress(10, "replay", stream=quiet, quiet=True) as p:
        p.set(10)
    assert quiet.getvalue() == ""
