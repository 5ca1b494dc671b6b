"""ATI serial F/T controller emulator (ASCII mode): echo, '>' prompt, CD/SB/QR/QS."""

from __future__ import annotations

from devices.emulators.base import PtyEmulator, num


class ATISerialEmulator(PtyEmulator):
    name = "ati-serial"
    SUPPORTED_FAULTS = ("garbage", "truncate", "status", "range")

    def __init__(self, link: str | None = None, *, counts_per_force: float = 1000.0,
                 counts_per_torque: float = 10000.0, **kw) -> None:
        kw.setdefault("rate_hz", 100.0)
        super().__init__(link, **kw)
        self.cpf = counts_per_force
        self.cpt = counts_per_torque
        self._line = b""
        self.ascii = False
        self.bias = [0] * 6
        self.commands: list[str] = []

    def driver_query(self) -> str:
        return f"counts_per_force={num(self.cpf)}&counts_per_torque={num(self.cpt)}"

    def on_boot(self) -> None:
        self.send(b"\r\nATI F/T controller (emulated)\r\n>")

    def on_input(self, data: bytes) -> None:
        if self.streaming:
            self.streaming = False  # any character stops the stream
            data = data[1:]
            self.send(b"\r\n>")
        for b in data:
            ch = bytes([b])
            if ch == b"\r":
                self._execute(self._line.strip().upper())
                self._line = b""
            elif ch != b"\n":
                self._line += ch

    def _execute(self, cmd: bytes) -> None:
        self.commands.append(cmd.decode("ascii", "replace"))
        self.send(cmd + b"\r\n")
        if cmd == b"CD A":
            self.ascii = True
        elif cmd == b"SB":
            self.bias = self._counts(self.frame_index, 0.0)
        elif cmd == b"QR":
            self.send(self.encode(self.frame_index, 0.0))
        elif cmd == b"QS":
            self.streaming = True
            return
        self.send(b">")

    def _counts(self, i: int, t: float) -> list[int]:
        v = self.signal(i, t)
        return [round(x * self.cpf) for x in v[:3]] + [round(x * self.cpt) for x in v[3:]]

    def counts_at(self, i: int, t: float) -> list[int]:
        return [c - b for c, b in zip(self._counts(i, t), self.bias, strict=True)]

    @staticmethod
    def record(error: int, counts: list[int]) -> bytes:
        return (f"{error},{','.join(f'{c:7d}' for c in counts)}\r\n").encode()

    def encode(self, i: int, t: float) -> bytes:
        return self.record(0, self.counts_at(i, t))

    def encode_fault(self, kind: str, i: int, t: float) -> bytes:
        counts = self.counts_at(i, t)
        if kind == "truncate":  # the line loses its end (cut before the last field)
            text = self.record(0, counts)
            cut = self.rng.randint(1, text.rfind(b","))
            return text[:cut] + b"\r\n"
        if kind == "status":
            return self.record(2, counts)
        counts[2] = 10**9  # range
        return self.record(0, counts)

    def garbage(self) -> bytes:
        """A line of noise (no line terminators inside, so it is exactly one bad line)."""
        raw = super().garbage()
        return raw.replace(b"\r", b"?").replace(b"\n", b"?") + b"\r\n"
