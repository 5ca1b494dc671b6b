"""The recording's channels, one module each, as python-can's ``io/`` has one per format.

Each module owns its topic, its JSON schema, the encoder that turns the loop's objects into a
message and the decoders that turn messages back into what replay, export, plot and the
tests use:

=========================  ==============  ===================================================
``/devices/<i>/samples``   ``samples``     every decoded sample of device i
``/forces/applied``        ``applied``     route and character forces, per tick while acting
``/forces/feedback``       ``feedback``    force commands to handles
``/characters/state``      ``state``       R, orientation, controller state, behaviour
``/session/events``        ``events``      started, connections, overruns, commands, stopped
``/session/loop``          ``loop``        once a second: loop timing and device counters
``/foxglove/transforms``   ``transforms``  foxglove.FrameTransforms: the characters' frames
``/foxglove/scene``        ``scene``       foxglove.SceneUpdate: floor, bodies, forces, proxies
``/characters/plot``       ``plot``        flat numbers per character, for plots
=========================  ==============  ===================================================

Bytes are chosen in :mod:`interact.channels.base` (``Channel.encoding``, ``ENCODINGS``), and
nowhere else.
"""

from __future__ import annotations

from typing import Any

from interact.channels import (
    applied,
    events,
    feedback,
    loop,
    plot,
    samples,
    scene,
    state,
    transforms,
)
from interact.channels.base import SCHEMA_ENCODING, Channel, decode

CHANNELS: tuple[Channel, ...] = (samples.CHANNEL, applied.CHANNEL, feedback.CHANNEL,
                                 state.CHANNEL, events.CHANNEL, loop.CHANNEL,
                                 transforms.CHANNEL, scene.CHANNEL, plot.CHANNEL)


def channel_of(topic: str) -> Channel:
    """The channel a topic belongs to (KeyError for a topic of no channel of ours)."""
    for c in CHANNELS:
        if c.matches(topic):
            return c
    raise KeyError(topic)


def messages_of(topic: str, encoding: str, data: bytes, schema_data: bytes | None) -> list[Any]:
    """The messages one MCAP message of ``topic`` holds (a topic of no channel of ours: its
    one message, if its encoding is one we read); ValueError when they cannot be read."""
    try:
        channel = channel_of(topic)
    except KeyError:
        return [decode(encoding, data)]
    return channel.messages(encoding, data, schema_data)


__all__ = ["CHANNELS", "SCHEMA_ENCODING", "Channel", "applied", "channel_of", "decode",
           "events", "feedback", "loop", "messages_of", "plot", "samples", "scene", "state",
           "transforms"]
