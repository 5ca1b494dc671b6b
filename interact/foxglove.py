"""Foxglove: the messages that let Foxglove draw a session in 3D and plot it (for the
recording and the live server alike), and the live server itself.

:class:`FoxgloveScene` builds, from the world, the ``/foxglove/transforms``,
``/foxglove/scene`` and ``/characters/plot`` messages (:mod:`interact.channels`); the session
writes them into its recording at ``scene_rate_hz`` and, with ``--foxglove``, hands them
(and ``/characters/state``) to a :class:`FoxgloveServer` at ``LIVE_RATE_HZ`` of the loop's
clock: never per tick, so the 1 kHz loop pays for it only at those rates.

The server is foxglove-sdk's WebSocket server (``pip install 'interact[foxglove]'``), in its
own ``foxglove.Context`` (nothing else of the process is published), bound to 127.0.0.1:8765
unless another address is given. Open it in Foxglove: Open connection -> Foxglove WebSocket
-> ws://127.0.0.1:8765.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from common.errors import UserError
from interact import channels
from sim.body import BodyShape

DEFAULT_ADDRESS = "127.0.0.1:8765"
LIVE_RATE_HZ = 60.0
LIVE_CHANNELS = (channels.transforms.CHANNEL, channels.scene.CHANNEL, channels.plot.CHANNEL,
                 channels.state.CHANNEL)


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT``, ``:PORT`` or ``HOST`` (port 8765; host 127.0.0.1)."""
    host, sep, port = text.strip().rpartition(":")
    if not sep:
        host, port = port, "8765"
    host = host.strip("[]") or "127.0.0.1"
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 0 <= number <= 65535:
        raise UserError(f"--foxglove {text}: give HOST:PORT, e.g. {DEFAULT_ADDRESS}")
    return host, number


class FoxgloveScene:
    """The Foxglove messages of a world (and its haptic proxies) at one moment."""

    def __init__(self, world: Any, haptics: Any = None, proxy_radius: float = 0.03) -> None:
        self.world = world
        self.haptics = haptics
        self.proxy_radius = proxy_radius
        self.shape = BodyShape.of_character(world.cfg.character)
        self.ids = list(range(world.n))
        self.bodies = channels.scene.bodies(self.shape, self.ids)

    def messages(self, t: float, stamp_ns: int, state: Any = None) -> list[tuple[str, dict]]:
        w = self.world
        s = w.state() if state is None else state
        proxies = None if self.haptics is None else self.haptics.coupling.proxy_state()[0]
        c = channels
        return [
            (c.transforms.CHANNEL.topic, c.transforms.message(s, stamp_ns, self.ids)),
            (c.scene.CHANNEL.topic, c.scene.message(self.shape, stamp_ns, self.ids,
                                                    w.applied_force, w.applied_point,
                                                    proxies, self.proxy_radius,
                                                    self.bodies)),
            (c.plot.CHANNEL.topic, c.plot.message(s, t, w.applied_force)),
        ]


class FoxgloveServer:
    """foxglove-sdk's WebSocket server with this session's channels, throttled."""

    def __init__(self, address: str = DEFAULT_ADDRESS, rate_hz: float = LIVE_RATE_HZ) -> None:
        try:
            import foxglove
        except ImportError:
            raise UserError("--foxglove needs foxglove-sdk: pip install 'interact[foxglove]'"
                            ) from None
        host, port = parse_address(address)
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name="interact", host=host, port=port,
                                                context=self.context)
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types
            raise UserError(f"--foxglove {address}: cannot listen there: {exc}") from None
        self.host, self.port = host, self.server.port
        self._channels = {c.topic: foxglove.Channel(
            c.topic, message_encoding=c.encoding, context=self.context,
            schema=foxglove.Schema(name=c.title, encoding=channels.SCHEMA_ENCODING,
                                   data=c.schema_data())) for c in LIVE_CHANNELS}
        self.period = 1.0 / rate_hz
        self._next = -np.inf
        self.sent = 0

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def due(self, t: float) -> bool:
        """Whether a frame is due at loop time ``t`` (s): at most ``rate_hz`` per second."""
        if t < self._next:
            return False
        self._next = max(self._next + self.period, t)
        return True

    def publish(self, messages: list[tuple[str, dict]]) -> None:
        now = time.time_ns()
        for topic, msg in messages:
            ch = self._channels[topic]
            ch.log(channels.channel_of(topic).encode(msg), log_time=now)
        self.sent += 1

    def close(self) -> None:
        self.server.stop()
