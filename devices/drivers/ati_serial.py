"""ATI serial F/T controller in ASCII mode: ``ati-serial://PORT``.

Facts from ../shared/PROTOCOLS.md (several independent drivers agree; not the ATI manual,
medium confidence): commands end with CR, the controller echoes them and prompts ``>``.
Set-up ``CD A`` (ASCII output), ``CD R`` (resolved F/T), optionally ``SB`` (bias), then
``QS`` streams records ``E, Fx, Fy, Fz, Tx, Ty, Tz`` CR LF; E is the error field (0 = OK),
values are counts: divide by ``counts_per_force`` / ``counts_per_torque`` (the controller's
calibration). Any character stops the stream. Binary mode is not used (layout unconfirmed).
A malformed line (wrong field count, not numbers) counts as one resync; E != 0 makes the
sample invalid.
"""

from __future__ import annotations

import numpy as np

from devices.base import DeviceSpec, Option
from devices.errors import HandshakeError
from devices.samples import Sample
from devices.serialdevice import SerialDevice
from devices.textlines import TEXT_LINES
from devices.transport import SerialTransport


def parse_records(lines: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    """(M, 7) float array of the well-formed records and the index of each in ``lines``."""
    parts = [ln.split(b",") for ln in lines]
    idx = [i for i, p in enumerate(parts) if len(p) == 7]
    if not idx:
        return np.empty((0, 7)), np.empty(0, np.intp)
    good = [parts[i] for i in idx]
    try:
        arr = np.array(good).astype(np.float64)  # bytes -> float, whitespace allowed
        return arr, np.asarray(idx)
    except ValueError:
        rows, keep = [], []
        for i, p in zip(idx, good, strict=True):
            try:
                rows.append([float(x) for x in p])
                keep.append(i)
            except ValueError:
                continue
        return np.asarray(rows, float).reshape(-1, 7), np.asarray(keep, np.intp)


class ATISerialDevice(SerialDevice):
    scheme = "ati-serial"
    kind = "force"
    description = "ATI serial F/T controller, ASCII QS streaming"
    BAUD = 38400
    DECODER = TEXT_LINES
    OPTIONS = (
        Option("counts_per_force", float, 1.0, "counts per N (controller calibration)",
               min=1e-12),
        Option("counts_per_torque", float, 1.0, "counts per N·m (controller calibration)",
               min=1e-12),
        Option("bias", bool, False, "send SB (bias) before streaming"),
        Option("timeout", float, 1.0, "seconds to wait for each prompt", min=0.01),
    )
    SPEC = DeviceSpec()

    def __init__(self, target: str = "", **kw) -> None:
        super().__init__(target, **kw)
        o = self.options
        self._per_count = np.array([1 / o["counts_per_force"]] * 3 +
                                   [1 / o["counts_per_torque"]] * 3)

    def _command(self, transport: SerialTransport, cmd: bytes) -> None:
        transport.write(cmd + b"\r")
        got = transport.read_until(b">", self.options["timeout"], max_bytes=1 << 20)
        if not got.endswith(b">") or cmd not in got:
            raise HandshakeError(
                f"{self.url}: no echo and prompt '>' for {cmd.decode()!r} within "
                f"{self.options['timeout']:g} s (got {got[-40:]!r}); is this an ATI F/T "
                f"controller at {self.options['baud']} baud?")

    def _handshake(self, transport: SerialTransport) -> None:
        transport.write(b"\r")  # stops a running stream; the controller prompts again
        transport.read_until(b">", self.options["timeout"], max_bytes=1 << 20)
        transport.reset_input()
        for cmd in (b"CD A", b"CD R") + ((b"SB",) if self.options["bias"] else ()):
            self._command(transport, cmd)
        transport.write(b"QS\r")
        self.info.model = "ATI F/T controller (ASCII)"


    def _decode(self, data: bytes, t_arrival_ns: int) -> list[Sample]:
        lines = self.decoder.feed(data)
        if not lines:
            return []
        rec, idx = parse_records(lines)
        self.decoder.count_bad(len(lines) - len(idx), first_ok=int(idx[0]) if len(idx) else None)
        if not rec.shape[0]:
            return []
        self.counters.frames += rec.shape[0]
        err = rec[:, 0]
        valid = err == 0
        reasons = None if valid.all() else [
            None if e == 0 else f"error field {int(e)}" for e in err.tolist()]
        extras = [{"error": int(e)} for e in err.tolist()]
        return self.force_samples(rec[:, 1:] * self._per_count, t_arrival_ns, valid=valid,
                                  reasons=reasons, extras=extras)
