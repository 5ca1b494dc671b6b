"""Base for drivers on a byte stream (serial port, USB CDC, pty, any pyserial URL).

A serial driver declares its facts as class attributes: ``BAUD`` (the ``baud`` option's
default, added to its ``OPTIONS`` here), ``DECODER`` (how its byte stream splits: a
:class:`devices.framing.FrameFormat` or :data:`devices.textlines.TEXT_LINES`) and, where
discovery should know it, ``USB_IDS``. It implements ``_handshake(transport)`` (configure the
device and start its stream; raise HandshakeError when it does not answer) and
``_decode(data, t_arrival_ns) -> list[Sample]``. Reconnects rerun the handshake with a fresh
decoder (``_new_decoder``).
"""

from __future__ import annotations

from typing import Any, ClassVar

from devices.base import Device, Option
from devices.samples import Sample
from devices.transport import SerialTransport


class SerialDevice(Device):
    BAUD: ClassVar[int] = 115200
    DECODER: ClassVar[Any] = None  # .decoder(counters): FrameFormat, TEXT_LINES
    BUS = "serial"
    READ_TIMEOUT_S: ClassVar[float] = 0.05
    OPTIONS: ClassVar[tuple[Option, ...]] = ()

    def __init_subclass__(cls, **kw: Any) -> None:
        """Give the driver's options the ``baud`` option, with its ``BAUD`` as default."""
        super().__init_subclass__(**kw)
        own = tuple(o for o in cls.OPTIONS if o.name != "baud")
        cls.OPTIONS = (Option("baud", int, cls.BAUD, "serial baud rate (ignored by ptys and "
                              "sockets)", min=1), *own)

    def __init__(self, target: str = "", **kw: Any) -> None:
        super().__init__(target, **kw)
        if not target:
            raise self._no_port()
        self.transport = SerialTransport(target, int(self.options.get("baud", self.BAUD)),
                                         timeout=self.READ_TIMEOUT_S, owner=self.url)

    def _no_port(self) -> Exception:
        from devices.errors import DeviceOptionError

        return DeviceOptionError(f"{self.url}: no port given (e.g. {self.scheme}:///dev/ttyUSB0)")

    def _connect(self) -> None:
        self.transport.open()
        try:
            self._handshake(self.transport)
        except BaseException:
            self.transport.close()
            raise
        self.decoder = self._new_decoder()
        self.info.port = self.target

    def _read(self) -> list[Sample]:
        data = self.transport.read_available()
        if not data:
            return []
        t = self.clock.now_ns()
        self.counters.bytes += len(data)
        return self._decode(data, t)

    def _disconnect(self) -> None:
        self.transport.close()

    def _handshake(self, transport: SerialTransport) -> None:
        raise NotImplementedError

    def _new_decoder(self) -> Any:
        return self.DECODER.decoder(self.counters)

    def _decode(self, data: bytes, t_arrival_ns: int) -> list[Sample]:
        raise NotImplementedError
