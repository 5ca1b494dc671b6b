"""ATI Net F/T / Axia over UDP (RDT): ``ati-netft://HOST[:PORT]``.

Facts from ../shared/PROTOCOLS.md (ros-drivers ati_netft_ros_driver): UDP port 49152;
request 8 bytes BE ``u16 0x1234, u16 command, u32 sample count`` (0x0002 start real-time
streaming with count 0 = endless, 0x0000 stop, 0x0042 software bias); each record 36 bytes
BE ``u32 rdt_sequence, u32 ft_sequence, u32 status, 6 x i32 counts``. Counts per force and
torque come from the device's configuration (``counts_per_force``/``counts_per_torque``,
1,000,000 by default as on many Net F/T calibrations). A non-zero status makes the sample
invalid; rdt_sequence gaps count as ``lost``; a sequence that steps back or repeats (the
device restarted) and a datagram that is not whole records count as a resync. No datagram
for ``timeout`` seconds while streaming is a disconnect; reconnecting re-sends the start
request.
"""

from __future__ import annotations

import socket
import struct
import time

import numpy as np

from devices.base import Device, DeviceSpec, Option
from devices.errors import DeviceError, DeviceOptionError, Disconnected, HandshakeError
from devices.samples import Sample

DEFAULT_PORT = 49152
RECORD = np.dtype([("rdt_sequence", ">u4"), ("ft_sequence", ">u4"), ("status", ">u4"),
                   ("counts", ">i4", (6,))])
assert RECORD.itemsize == 36
CMD_STOP, CMD_START, CMD_BIAS = 0x0000, 0x0002, 0x0042


def request(command: int, count: int = 0) -> bytes:
    return struct.pack(">HHI", 0x1234, command, count)


class ATINetFTDevice(Device):
    scheme = "ati-netft"
    kind = "force"
    description = "ATI Net F/T / Axia, RDT over UDP"
    OPTIONS = (
        Option("counts_per_force", float, 1_000_000.0, "counts per N", min=1e-12),
        Option("counts_per_torque", float, 1_000_000.0, "counts per N·m", min=1e-12),
        Option("bias", bool, False, "send a software bias request at start"),
        Option("timeout", float, 1.0, "seconds without a record that mean disconnected",
               min=0.01),
    )
    SPEC = DeviceSpec()

    def __init__(self, target: str = "", **kw) -> None:
        super().__init__(target, **kw)
        host, _, port = target.strip("/").partition(":")
        if not host:
            raise DeviceOptionError(f"{self.url}: no host given (e.g. ati-netft://192.168.1.1)")
        try:
            self.address = (host, int(port) if port else DEFAULT_PORT)
        except ValueError:
            raise DeviceOptionError(f"{self.url}: port {port!r} is not a number") from None
        if not 1 <= self.address[1] <= 65535:
            raise DeviceOptionError(f"{self.url}: port {port}: must be 1 to 65535")
        o = self.options
        self._per_count = np.array([1 / o["counts_per_force"]] * 3 +
                                   [1 / o["counts_per_torque"]] * 3)
        self.sock: socket.socket | None = None
        self._last_seq: int | None = None
        self._last_rx = 0.0
        self._synced = False
        self._pending: list[bytes] = []

    def _connect(self) -> None:
        self._disconnect()
        try:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            # room for ~0.5 s of 7 kHz records if the reader is held up (best effort)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
            s.connect(self.address)
        except OSError as exc:
            raise DeviceError(f"{self.url}: cannot reach {self.address[0]}: "
                              f"{exc.strerror or exc}") from None
        s.settimeout(self.options["timeout"])
        self.sock = s
        try:
            if self.options["bias"]:
                s.send(request(CMD_BIAS))
            s.send(request(CMD_START, 0))
            first = s.recv(65536)
        except (TimeoutError, ConnectionRefusedError, OSError):
            self._disconnect()
            raise HandshakeError(
                f"{self.url}: no RDT record within {self.options['timeout']:g} s after the start "
                f"request to {self.address[0]}:{self.address[1]} (is the Net F/T there, RDT "
                "enabled, and the UDP port not firewalled?)") from None
        s.settimeout(0.05)
        self._last_seq = None
        self._last_rx = time.monotonic()
        self._synced = False
        self._pending = [first]
        self.info.port = f"{self.address[0]}:{self.address[1]}"
        self.info.model = "ATI Net F/T (RDT)"

    def _read(self) -> list[Sample]:
        sock = self.sock
        if sock is None:
            raise Disconnected("socket closed")
        grams, self._pending = self._pending, []
        try:
            grams.append(sock.recv(65536))
            sock.setblocking(False)
            try:
                for _ in range(10_000):
                    grams.append(sock.recv(65536))
            except BlockingIOError:
                pass
            finally:
                sock.settimeout(0.05)
        except TimeoutError:
            pass
        except OSError as exc:  # ICMP port unreachable: the device is gone
            raise Disconnected(f"{self.info.port}: {exc.strerror or exc}") from None
        now = time.monotonic()
        if not grams:
            if now - self._last_rx > self.options["timeout"]:
                raise Disconnected(f"{self.info.port}: no RDT record for "
                                   f"{self.options['timeout']:g} s")
            return []
        self._last_rx = now
        return self._decode(grams, self.clock.now_ns())

    def _decode(self, grams: list[bytes], t_arrival_ns: int) -> list[Sample]:
        good = []
        for g in grams:
            self.counters.bytes += len(g)
            if g and len(g) % RECORD.itemsize == 0:
                good.append(g)
                self._synced = True
            elif self._synced:
                self.counters.resyncs += 1
        if not good:
            return []
        rec = np.frombuffer(b"".join(good), RECORD)
        self.counters.frames += rec.size
        seq = rec["rdt_sequence"].astype(np.int64)
        prev = self._last_seq
        full = seq if prev is None else np.concatenate(([prev], seq))
        # records skipped (mod 2^32, the counter wraps); a step back or a repeat (the device
        # restarted its counter, or the network reordered) is a resync, never ~2^32 lost
        skipped = (np.diff(full) - 1) % (1 << 32)
        back = skipped >= (1 << 31)
        self.counters.lost += int(skipped[~back].sum())
        self.counters.resyncs += int(back.sum())
        self._last_seq = int(seq[-1])
        status = rec["status"]
        valid = status == 0
        reasons = None if valid.all() else [
            None if s == 0 else f"status 0x{s:08x}" for s in status.tolist()]
        extras = [{"rdt_sequence": a, "ft_sequence": b, "status": c} for a, b, c in
                  zip(seq.tolist(), rec["ft_sequence"].tolist(), status.tolist(), strict=True)]
        return self.force_samples(rec["counts"].astype(np.float64) * self._per_count,
                                  t_arrival_ns, valid=valid, reasons=reasons, extras=extras)

    def _disconnect(self) -> None:
        if self.sock is not None:
            try:
                self.sock.send(request(CMD_STOP))
            except OSError:
                pass
            self.sock.close()
            self.sock = None
