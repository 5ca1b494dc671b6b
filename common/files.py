"""Output files that appear whole or not at all.

An output is written to a hidden sibling (``.NAME.partial-PID.SUFFIX``) and renamed over the
target only once complete, as git and SQLite do: a full disk, an error or Ctrl-C midway
leaves the previous file (if any) untouched and no half-written one; the sibling is removed.
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from common.errors import UserError


def partial_path(path: str | Path) -> Path:
    """Where ``path`` is written until it is complete (same folder, same suffix, so tools
    that pick a format from the suffix still do)."""
    p = Path(path)
    return p.with_name(f".{p.stem}.partial-{os.getpid()}{p.suffix}")


def cannot_write(path: str | Path, exc: OSError) -> UserError:
    """The one-line error for an output that could not be written."""
    return UserError(f"{path}: cannot write: {exc.strerror or exc}; nothing was written there")


def finish_partial(tmp: Path, path: str | Path) -> None:
    """Move a complete ``tmp`` (from :func:`partial_path`) onto ``path``."""
    try:
        os.replace(tmp, path)
    except OSError as exc:
        discard(tmp)
        raise cannot_write(path, exc) from None


def discard(tmp: Path) -> None:
    with contextlib.suppress(OSError):
        tmp.unlink()


@contextlib.contextmanager
def atomic_output(path: str | Path, mode: str = "w", **open_kw: object) -> Iterator[IO]:
    """``with atomic_output("out.csv", newline="") as f: ...``: the file object of the
    partial sibling; on a clean exit it is flushed to disk and renamed onto ``path``, on any
    exception removed. Write errors (a full disk) become a :func:`cannot_write` error."""
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{p}: is a folder; give a file name")
    tmp = partial_path(p)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        f = open(tmp, mode, **open_kw)  # noqa: SIM115 - closed below on every path
    except OSError as exc:
        raise cannot_write(p, exc) from None
    try:
        try:
            yield f
            f.flush()
            os.fsync(f.fileno())
        finally:
            f.close()
    except OSError as exc:
        discard(tmp)
        if exc.filename not in (None, str(tmp)):  # the caller's own error (reading an input)
            raise
        raise cannot_write(p, exc) from None
    except BaseException:
        discard(tmp)
        raise
    finish_partial(tmp, p)


MiB = 1 << 20


def read_bounded(path: str | Path, limit: int) -> bytes:
    """The bytes of ``path``, read in one bounded call: an input that is larger than
    ``limit`` (``/dev/zero``, a wrong file) is an OSError (EFBIG) naming the bound, never an
    unbounded read."""
    with open(path, "rb") as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        size = f"{limit / MiB:g} MiB" if limit >= MiB else f"{limit} bytes"
        raise OSError(errno.EFBIG, f"larger than {size}, the limit for this kind of file")
    return data
