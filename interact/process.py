"""The session in its own process: :class:`SessionProcess` starts a :class:`Session` in a
child (spawn), shows it to the parent through a seqlocked shared-memory snapshot and takes
commands on a queue, so a window in the parent never holds the loop's GIL."""

from __future__ import annotations

import contextlib
import queue as queue_mod
import signal
import threading
import time
from collections.abc import Sequence
from typing import Any

from common.errors import UserError
from interact.session import Session, SessionResult
from interact.session_config import SessionOptions

SNAPSHOT_WAIT_S = 0.005  # a few ticks: a loop further behind shows its last snapshot


def _child_main(opts: SessionOptions, shm_name: str, n_dev: int, commands: Any,
                results: Any, feeds: dict[str, Any]) -> None:
    from interact.loop_snapshot import SnapshotBuffer

    _die_with_parent()
    if feeds:  # the window's mouse pokes arrive on these queues (devices/drivers/mouse.py feeds)
        from devices.drivers.mouse import PokeFeed, attach_feed

        for name, q in feeds.items():
            attach_feed(name, PokeFeed(q))
    snap = SnapshotBuffer(opts.n_characters, n_dev, name=shm_name, create=False)
    try:
        session = Session(opts, snapshot=snap, commands=commands)
        results.put(("ready", None))
        result = session.run()
        results.put(("done", result))
    except UserError as exc:
        results.put(("error", str(exc)))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent as one line
        results.put(("error", f"session process failed: {type(exc).__name__}: {exc}"))
    finally:
        snap.close()


def _die_with_parent() -> None:
    """SIGTERM this process when its parent dies, so the recording is still closed."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class SessionProcess:
    """A session in a child process: ``snapshot()`` to look, ``send()`` to command.

    ``feeds`` names the ``mouse://FEED`` feeds whose pokes come from this process: for each,
    :meth:`feed_queue` is the queue to give the window's :class:`devices.drivers.mouse.PokeFeed`."""

    def __init__(self, opts: SessionOptions, feeds: Sequence[str] = ()) -> None:
        import multiprocessing as mp

        from interact.loop_snapshot import SnapshotBuffer

        self.opts = opts
        ctx = mp.get_context("spawn")
        self.snap = SnapshotBuffer(opts.n_characters, len(opts.devices))
        self.commands = ctx.Queue()
        self.results = ctx.Queue()
        self.feeds = {name: ctx.Queue() for name in feeds}
        self._send_lock = threading.Lock()  # one count per command, from any thread
        self.proc = ctx.Process(target=_child_main, name="interact session", daemon=True,
                                args=(opts, self.snap.name, len(opts.devices), self.commands,
                                      self.results, self.feeds))
        self.result: SessionResult | None = None
        self.error: str | None = None

    def start(self, timeout: float = 60.0) -> SessionProcess:
        """Start the child and wait until its devices are open (errors are raised here)."""
        self.proc.start()
        kind, value = self._get(timeout)
        if kind == "error":
            self.proc.join(5)
            raise UserError(value)
        return self

    def _get(self, timeout: float) -> tuple[str, Any]:
        deadline = time.monotonic() + timeout
        while True:
            try:
                return self.results.get(timeout=0.2)
            except queue_mod.Empty:
                if not self.proc.is_alive():
                    return ("error", f"session process exited (code {self.proc.exitcode})")
                if time.monotonic() > deadline:
                    return ("error", "session process did not start in time")

    def snapshot(self):
        """The loop now: asked for, and written by the loop's next tick (waited for up to
        ``SNAPSHOT_WAIT_S``; else the last one written, or None before the first)."""
        return self.snap.read(fresh_s=SNAPSHOT_WAIT_S)

    def send(self, command: str) -> None:
        """``stop``, ``pause``, ``resume``, ``reset``, ``replay`` (the last push) or
        ``speed X``."""
        with self._send_lock:
            self.commands.put(command)
            self.snap.command_sent()

    def feed_queue(self, name: str = "default") -> Any:
        return self.feeds[name]

    @property
    def running(self) -> bool:
        return self.proc.is_alive() and self.result is None and self.error is None

    def wait(self, timeout: float | None = None) -> SessionResult | None:
        """Wait for the session to end; its result (or None, ``error`` set)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.result is None and self.error is None:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            if remaining == 0.0:
                return None
            kind, value = self._get(remaining if remaining is not None else 1e9)
            if kind == "done":
                self.result = value
            elif kind == "error":
                self.error = value
        self.proc.join(5)
        return self.result

    def stop(self, timeout: float = 10.0) -> SessionResult | None:
        if self.proc.pid is None:  # never started
            return None
        if self.proc.is_alive():
            with contextlib.suppress(Exception):
                self.send("stop")
        result = self.wait(timeout)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(5)
        return result

    def close(self) -> None:
        self.snap.close()
