"""Output paths: whether a file can be written there, said before anything runs, in one line
that names the option (``--record out/s.mcap: cannot write: out is a file, not a
directory``)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import IO, Any

from common.errors import UserError


def check_writable(path: str | Path, what: str) -> Path:
    """Refuse a path where no file can be created: a directory, a file standing where a
    parent directory must go, a parent without write permission. Missing parents are fine
    (:func:`open_for_writing` makes them)."""
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{what} {p}: is a directory")
    blocker = next((a for a in p.parents if a.exists() and not a.is_dir()), None)
    if blocker is not None:
        raise UserError(f"{what} {p}: cannot write: {blocker} is a file, not a directory")
    parent = next((a for a in p.parents if a.exists()), Path("."))
    if not os.access(parent, os.W_OK):
        raise UserError(f"{what} {p}: cannot write: permission denied on {parent}")
    return p


def open_for_writing(path: str | Path, what: str, mode: str = "w", **kw: Any) -> IO[Any]:
    """Open ``path`` for writing, creating its parent directories; errors as one line."""
    p = check_writable(path, what)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        return p.open(mode, **kw)
    except OSError as exc:
        raise UserError(f"{what} {p}: cannot write: {exc.strerror or exc}") from None
