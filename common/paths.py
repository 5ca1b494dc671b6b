"""Files in and out: whether an output can be written, said before anything runs, in one line
that names the option (``--record out/s.mcap: cannot write: out is a file, not a
directory``); outputs that appear whole or not at all; inputs read with a size bound.

A whole-or-nothing output (:func:`atomic_output`) is written to a hidden sibling
(``.NAME.partial-PID.SUFFIX``) and renamed over the target only once complete, as git and
SQLite do: a full disk, an error or Ctrl-C midway leaves the previous file (if any) untouched
and no half-written one. Recordings are the exception: they stream (:func:`open_for_writing`)
so that a killed session keeps what it wrote.
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from common.errors import UserError

MiB = 1 << 20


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


def partial_path(path: str | Path) -> Path:
    """Where ``path`` is written until it is complete (same folder, same suffix, so tools
    that pick a format from the suffix still do)."""
    p = Path(path)
    return p.with_name(f".{p.stem}.partial-{os.getpid()}{p.suffix}")


def cannot_write(path: str | Path, exc: OSError, what: str = "") -> UserError:
    """The one-line error for a whole-or-nothing output that could not be written."""
    return UserError(f"{what + ' ' if what else ''}{path}: cannot write: "
                     f"{exc.strerror or exc}; nothing was written there")


def finish_partial(tmp: Path, path: str | Path, what: str = "") -> None:
    """Move a complete ``tmp`` (from :func:`partial_path`) onto ``path``."""
    try:
        os.replace(tmp, path)
    except OSError as exc:
        discard(tmp)
        raise cannot_write(path, exc, what) from None


def discard(tmp: Path) -> None:
    with contextlib.suppress(OSError):
        tmp.unlink()


class PartialFile:
    """An output written whole or not at all: :attr:`file` is the partial sibling;
    :meth:`commit` flushes it to disk and renames it onto the target, :meth:`discard`
    removes it. Write errors (a full disk) become a :func:`cannot_write` error."""

    def __init__(self, path: str | Path, what: str, mode: str = "w", **kw: Any) -> None:
        self.path = check_writable(path, what)
        self.what = what
        self.tmp = partial_path(self.path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.file: IO[Any] = self.tmp.open(mode, **kw)
        except OSError as exc:
            raise cannot_write(self.path, exc, what) from None

    def commit(self) -> None:
        try:
            self.file.flush()
            os.fsync(self.file.fileno())
            self.file.close()
        except OSError as exc:
            self.discard()
            raise cannot_write(self.path, exc, self.what) from None
        finish_partial(self.tmp, self.path, self.what)

    def discard(self) -> None:
        with contextlib.suppress(OSError):
            self.file.close()
        discard(self.tmp)


@contextlib.contextmanager
def atomic_output(path: str | Path, what: str, mode: str = "w", **kw: Any) -> Iterator[IO[Any]]:
    """``with atomic_output("out.csv", "--out", newline="") as f: ...``: a
    :class:`PartialFile` committed on a clean exit, discarded on any exception."""
    out = PartialFile(path, what, mode, **kw)
    try:
        yield out.file
    except OSError as exc:
        out.discard()
        if exc.filename not in (None, str(out.tmp)):  # the caller's own error (an input)
            raise
        raise cannot_write(out.path, exc, what) from None
    except BaseException:
        out.discard()
        raise
    out.commit()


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


def check_not_input(out: str | Path | None, inputs: dict[str, str | Path | None],
                    what: str) -> None:
    """Refuse an output that is one of the command's inputs (``replay X.mcap --record
    X.mcap``) or another of its outputs: ``inputs`` maps each one's option name (or
    "FILE") to its path."""
    if out is None:
        return
    for name, path in inputs.items():
        if path is None:
            continue
        try:
            same = Path(out).resolve() == Path(path).resolve() or os.path.samefile(out, path)
        except OSError:  # one of them does not exist (yet): not the same file
            same = False
        if same:
            raise UserError(f"{what} {out}: is the same file as {name} {path}; refusing to "
                            "overwrite it")
