"""Emulator plumbing: a pty with a stable symlink, a streaming thread, injectable faults.

A protocol emulator subclasses :class:`PtyEmulator` and implements:

``on_input(data)``
    Bytes the driver wrote (commands); answer with :meth:`send`. Set ``self.streaming``.
``encode(i, t)``
    The bytes of stream frame number ``i`` at emulator time ``t`` (s), clean.
``encode_fault(kind, i, t)``
    The bytes for an injected fault of ``kind`` in place of / next to frame ``i``.

The thread writes frames at ``rate_hz`` while ``streaming``; each frame is replaced by a
fault with the probabilities in :class:`Faults` (seeded, so runs repeat). ``injected``
counts what was really sent, so a test can compare it with the driver's counters.
:meth:`hang_up` closes the pty (the driver sees the port vanish); :meth:`restart` makes a
new pty behind the same symlink (the port "comes back"). :meth:`write_raw` lets a test
send exact bytes (bursts, byte-at-a-time) with the stream stopped.
"""

from __future__ import annotations

import collections
import errno
import math
import os
import random
import select
import socket
import tempfile
import threading
import time
import tty
from dataclasses import dataclass, fields
from typing import ClassVar, Self


def num(x: float) -> str:
    """A number for a URL query (no '+', which a query reads as a space)."""
    return str(int(x)) if float(x).is_integer() else repr(float(x))


FAULT_KINDS = ("garbage", "bad_checksum", "truncate", "status", "nan", "range")


@dataclass
class Faults:
    """Per-frame probabilities of each fault, and an optional hang-up schedule.

    garbage: random bytes before the frame; bad_checksum: the frame with a wrong check;
    truncate: the frame cut short; status: the device flags the sample invalid; nan: a
    non-finite value (float protocols) ; range: a value beyond the sensor range.
    hangup_after: seconds of streaming before the pty is closed; hangup_for: seconds until
    it comes back (0 = never).
    """

    garbage: float = 0.0
    bad_checksum: float = 0.0
    truncate: float = 0.0
    status: float = 0.0
    nan: float = 0.0
    range: float = 0.0
    hangup_after: float = 0.0
    hangup_for: float = 1.0

    @classmethod
    def parse(cls, text: str) -> Faults:
        """``"garbage=0.01,bad_checksum=0.01,hangup_after=5"``; a bare name means 0.01."""
        f = cls()
        names = {x.name for x in fields(cls)}
        for part in filter(None, (p.strip() for p in text.split(","))):
            key, _, value = part.partition("=")
            key = key.strip().replace("-", "_")
            if key not in names:
                raise ValueError(f"unknown fault {key!r} (known: {', '.join(sorted(names))})")
            try:
                v = float(value) if value else 0.01
            except ValueError:
                raise ValueError(f"fault {key}={value!r}: must be a number") from None
            if not math.isfinite(v) or v < 0 or (key in FAULT_KINDS and v > 1):
                raise ValueError(f"fault {key}={value!r}: out of range")
            setattr(f, key, v)
        return f

    def any_frame_fault(self) -> bool:
        return any(getattr(self, k) > 0 for k in FAULT_KINDS)


class Emulator:
    """Common part of pty and UDP emulators: the stream schedule and fault injection."""

    name: ClassVar[str] = ""
    SUPPORTED_FAULTS: ClassVar[tuple[str, ...]] = FAULT_KINDS

    def __init__(self, *, rate_hz: float = 1000.0, faults: Faults | None = None,
                 seed: int = 0, auto_stream: bool = True) -> None:
        if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz)
                and 0 < rate_hz <= 100_000):
            raise ValueError(f"rate {rate_hz!r}: must be a number of frames per second, "
                             "> 0 and <= 100000")
        self.rate_hz = rate_hz
        # False: the handshake runs as on the device but frames are only sent by write_raw
        self.auto_stream = auto_stream
        self.faults = faults or Faults()
        for k in FAULT_KINDS:
            if getattr(self.faults, k) > 0 and k not in self.SUPPORTED_FAULTS:
                raise ValueError(f"{self.name} emulator cannot inject {k!r} "
                                 f"(supported: {', '.join(self.SUPPORTED_FAULTS)})")
        self.rng = random.Random(seed)
        self.streaming = False
        self.injected: collections.Counter[str] = collections.Counter()
        self.frame_index = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._stream_started: float | None = None
        self._clean_next = False

    # --- life cycle ---------------------------------------------------------------------
    def start(self) -> Self:
        """Open the endpoint (:meth:`_open`) and start the thread that serves it (:meth:`_run`)."""
        self._open()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"emulator {self.name}",
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread (2 s at most), then release the endpoint (:meth:`_close`)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _open(self) -> None:
        raise NotImplementedError

    def _close(self) -> None:
        raise NotImplementedError

    def _run(self) -> None:
        raise NotImplementedError

    # --- protocol hooks ----------------------------------------------------------------
    def driver_query(self) -> str:
        """The URL query the driver needs to read this emulator as configured ('' = none)."""
        return ""

    def driver_url(self) -> str:
        q = self.driver_query()
        return f"{self.name}://{self.port}" + (f"?{q}" if q else "")

    def encode(self, i: int, t: float) -> bytes:
        raise NotImplementedError

    def encode_fault(self, kind: str, i: int, t: float) -> bytes:
        raise NotImplementedError

    # --- fault-aware frame source -------------------------------------------------------
    def next_pieces(self) -> list[bytes]:
        """The next stream frame, with faults drawn from :class:`Faults`: a list of pieces
        (a garbage fault is its own piece before a clean frame; UDP sends each as a datagram).

        A fault is always followed by a clean frame, so every injected fault is one separate
        event on the wire and ``injected`` can be compared with the driver's counters.
        """
        f = self.faults
        kind = "good"
        if not self._clean_next:
            if f.garbage and self.rng.random() < f.garbage:
                kind = "garbage"
            else:
                for k in ("bad_checksum", "truncate", "status", "nan", "range"):
                    p = getattr(f, k)
                    if p and self.rng.random() < p:
                        kind = k
                        break
        self._clean_next = kind != "good"
        if kind == "garbage":
            return self.script(["garbage", "good"])
        return self.script([kind])

    def script(self, kinds: list[str]) -> list[bytes]:
        """The pieces for an exact sequence of ``good`` frames, ``garbage`` runs and faults
        (tests send these with :meth:`write_raw` and know what the driver must count)."""
        out = []
        for kind in kinds:
            self.injected[kind] += 1
            if kind == "garbage":
                out.append(self.garbage())
                continue
            i = self.frame_index
            self.frame_index += 1
            t = self.frame_time(i)
            out.append(self.encode(i, t) if kind == "good" else self.encode_fault(kind, i, t))
        return out

    def frame_time(self, i: int) -> float:
        """Emulator time of frame ``i``: on the nominal grid, so values repeat run to run."""
        return i / self.rate_hz if self.rate_hz > 0 else 0.0

    FRAME_LEN: ClassVar[int] = 0  # binary protocols: garbage never a whole number of frames

    def garbage(self) -> bytes:
        """1–40 random bytes (may contain sync bytes), never a whole number of frame lengths
        (that would be indistinguishable from corrupted frames)."""
        while True:
            n = self.rng.randint(1, 40)
            if not self.FRAME_LEN or n % self.FRAME_LEN:
                return bytes(self.rng.getrandbits(8) for _ in range(n))

    @staticmethod
    def signal(i: int, t: float) -> tuple[float, float, float, float, float, float]:
        """A smooth wrench the emulators stream by default (N, N·m)."""
        return (5.0 * math.sin(2 * math.pi * 0.5 * t), 2.0 * math.cos(2 * math.pi * 0.3 * t),
                10.0 + 3.0 * math.sin(2 * math.pi * 1.1 * t), 0.1 * math.sin(t),
                0.05 * math.cos(t), 0.02 * math.sin(2 * t))


def is_pty_link(path: str) -> bool:
    """Whether ``path`` is a symlink to a pseudo-terminal: an emulator's link (maybe left by
    one that was killed), the only thing an emulator may replace or remove."""
    try:
        return os.path.islink(path) and os.readlink(path).startswith("/dev/pts/")
    except OSError:
        return False


def check_link_path(path: str) -> None:
    """Refuse a ``--link`` path that exists and is not an emulator's pty link (a file, a
    folder, another link): the emulator would replace it, then delete it on exit."""
    if os.path.lexists(path) and not is_pty_link(path):
        raise ValueError(f"--link {path}: exists and is not an emulator's pty link; refusing "
                         "to replace it (choose a new path)")


class PtyEmulator(Emulator):
    """A device on the far end of a pseudo-terminal, reachable at :attr:`port` (a symlink).
    The link replaces nothing but an earlier emulator's link (:func:`check_link_path`)."""

    def __init__(self, link: str | None = None, **kw) -> None:
        super().__init__(**kw)
        if link is None:
            self._tmpdir = tempfile.mkdtemp(prefix="interact-emu-")
            link = os.path.join(self._tmpdir, f"tty{self.name or 'EMU'}")
        else:
            check_link_path(link)
            self._tmpdir = None
        self.port = link
        self._master: int | None = None
        self._slave: int | None = None
        self._lock = threading.Lock()
        self._hung_up = threading.Event()
        self._hung_at: float | None = None

    # --- pty management -----------------------------------------------------------------
    def _make_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)  # no echo, no line discipline: bytes pass through unchanged
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        check_link_path(self.port)
        while True:  # a fresh name beside it (symlink never overwrites), then renamed over
            tmp = f"{self.port}.{os.getpid()}-{random.getrandbits(32):08x}.new"
            try:
                os.symlink(os.ttyname(slave), tmp)
                break
            except FileExistsError:
                continue
        os.replace(tmp, self.port)

    def _open(self) -> None:
        self._make_pty()
        self.on_boot()

    def _remove_link(self) -> None:
        """Remove our link (nothing else, should something have replaced it meanwhile)."""
        if is_pty_link(self.port):
            os.unlink(self.port)

    def _close(self) -> None:
        self._close_pty()
        self._remove_link()
        if self._tmpdir:
            try:
                os.rmdir(self._tmpdir)
            except OSError:
                pass

    def _close_pty(self) -> None:
        with self._lock:
            for fd in (self._master, self._slave):
                if fd is not None:
                    os.close(fd)
            self._master = self._slave = None

    def hang_up(self) -> None:
        """Close the pty and remove its path, as an unplugged USB adapter: the driver's reads
        fail and the port no longer opens until :meth:`restart`."""
        self._hung_up.set()
        self._close_pty()
        self._remove_link()
        self.streaming = False
        self.injected["hangup"] += 1

    def restart(self) -> None:
        """A fresh pty behind the same path, the device freshly powered up."""
        with self._lock:
            self._make_pty()
        self.reset_state()
        self.on_boot()
        self._hung_up.clear()

    # --- protocol hooks -----------------------------------------------------------------
    def on_boot(self) -> None:
        """Power-up behaviour (banner, start streaming)."""

    def reset_state(self) -> None:
        """Forget configuration on restart."""
        self.streaming = False

    def on_input(self, data: bytes) -> None:
        raise NotImplementedError

    # --- I/O ----------------------------------------------------------------------------
    def send(self, data: bytes) -> int:
        """Write to the driver; bytes that do not fit in the pty buffer are lost (as on a
        UART nobody reads). Returns bytes written."""
        with self._lock:
            if self._master is None:
                return 0
            sent = 0
            view = memoryview(data)
            deadline = time.monotonic() + 0.5  # give up after 0.5 s without progress
            while sent < len(data):
                try:
                    sent += os.write(self._master, view[sent:])
                    deadline = time.monotonic() + 0.5
                except BlockingIOError:
                    if time.monotonic() > deadline:
                        break
                    select.select([], [self._master], [], 0.01)
                except OSError as exc:
                    if exc.errno in (errno.EIO, errno.EBADF):
                        break
                    raise
            return sent

    def write_raw(self, data: bytes | list[bytes], chunk: int | None = None,
                  pause: float = 0.0) -> None:
        """Send exact bytes, optionally ``chunk`` bytes at a time with ``pause`` s between."""
        if isinstance(data, list):
            data = b"".join(data)
        if chunk is None:
            self.send(data)
            return
        for k in range(0, len(data), chunk):
            self.send(data[k:k + chunk])
            if pause:
                time.sleep(pause)

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            period = 1.0 / self.rate_hz if self.rate_hz > 0 else 0.0
            if self._hung_up.is_set():
                if self._maybe_come_back():
                    next_t = time.monotonic()
                continue
            master = self._master
            timeout = max(0.0, next_t - time.monotonic()) if self.streaming else 0.02
            try:
                ready, _, _ = select.select([master], [], [], min(timeout, 0.02))
            except (OSError, ValueError, TypeError):
                continue
            if ready:
                try:
                    data = os.read(master, 4096)
                except BlockingIOError:
                    data = b""
                except OSError:
                    data = b""
                if data:
                    self.on_input(data)
            if self.streaming and period and self.auto_stream:
                now = time.monotonic()
                if self._stream_started is None:
                    self._stream_started = now
                if now >= next_t:
                    n = min(int((now - next_t) / period) + 1, 1000)
                    self.send(b"".join(b"".join(self.next_pieces()) for _ in range(n)))
                    next_t += n * period
                    if now - next_t > 0.5:  # fell far behind (suspended): do not flood
                        next_t = now
                hang = self.faults.hangup_after
                if hang and now - self._stream_started >= hang:
                    self.hang_up()
                    self._hung_at = now
            else:
                next_t = time.monotonic()
                self._stream_started = None if not self.streaming else self._stream_started

    def _maybe_come_back(self) -> bool:
        back = self.faults.hangup_for
        hung_at = self._hung_at
        if back > 0 and hung_at is not None and time.monotonic() - hung_at >= back:
            self._hung_at = None
            self._stream_started = None
            self.restart()
            return True
        self._stop.wait(0.02)
        return False


class UdpEmulator(Emulator):
    """A device answering on a loopback UDP port; :attr:`port` is ``127.0.0.1:N``.

    Subclasses implement ``on_datagram(data, addr)``, ``encode`` / ``encode_fault`` and set
    ``self.streaming`` and ``self.client`` (where stream datagrams go). Each piece from
    :meth:`next_pieces` is its own datagram (so a garbage fault is a separate datagram).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0, **kw) -> None:
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise ValueError(f"port {port!r}: must be 0 to 65535 (0: any free port)")
        super().__init__(**kw)
        self.host = host
        self._port = port
        self.sock: socket.socket | None = None
        self.client: tuple[str, int] | None = None
        self.remaining = 0  # records left to send (0 = endless)

    @property
    def port(self) -> str:
        return f"{self.host}:{self._port}"

    def _bind(self) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((self.host, self._port))
        self._port = s.getsockname()[1]
        s.setblocking(False)
        self.sock = s

    def _open(self) -> None:
        self._bind()

    def _close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    def hang_up(self) -> None:
        """Stop answering: the socket closes (the driver sees no data, or ICMP refusals)."""
        sock, self.sock = self.sock, None
        self.streaming = False
        self.client = None
        if sock is not None:
            sock.close()
        self.injected["hangup"] += 1

    def restart(self) -> None:
        """Back on the same port, freshly booted (not streaming until asked)."""
        self.streaming = False
        self._bind()

    def on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        raise NotImplementedError

    def send_chunk(self, data: bytes) -> None:
        if self.sock is not None and self.client is not None:
            try:
                self.sock.sendto(data, self.client)
            except OSError:
                pass

    def _run(self) -> None:
        next_t = time.monotonic()
        hung_at: float | None = None
        started: float | None = None
        while not self._stop.is_set():
            sock = self.sock
            if sock is None:
                if hung_at is None:
                    hung_at = time.monotonic()
                back = self.faults.hangup_for
                if back > 0 and time.monotonic() - hung_at >= back:
                    hung_at = started = None
                    self.restart()
                self._stop.wait(0.02)
                continue
            period = 1.0 / self.rate_hz if self.rate_hz > 0 else 0.0
            timeout = max(0.0, next_t - time.monotonic()) if self.streaming else 0.02
            try:
                ready, _, _ = select.select([sock], [], [], min(timeout, 0.02))
            except (OSError, ValueError):
                continue
            if ready:
                try:
                    data, addr = sock.recvfrom(65536)
                    self.on_datagram(data, addr)
                except OSError:
                    pass
            now = time.monotonic()
            if not (self.streaming and period and self.auto_stream):
                next_t, started = now, None
                continue
            started = started or now
            if now >= next_t:
                n = min(int((now - next_t) / period) + 1, 1000)
                for _ in range(n):
                    for piece in self.next_pieces():
                        self.send_chunk(piece)
                    if self.remaining:
                        self.remaining -= 1
                        if not self.remaining:
                            self.streaming = False
                            break
                next_t += n * period
                if now - next_t > 0.5:
                    next_t = now
            if self.faults.hangup_after and now - started >= self.faults.hangup_after:
                self.hang_up()
