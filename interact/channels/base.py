"""What every channel shares: the :class:`Channel` record, the schema building blocks, and the
message encodings (the one place where bytes are chosen: JSON today).

A channel module (``samples``, ``applied``, ...) declares ``CHANNEL = Channel(topic, schema)``
and the functions that turn the project's objects into messages and back. The recorder asks
the channel for the bytes (:meth:`Channel.encode`), the reader for the message
(:func:`decode`, by the encoding the file names, so files written before an encoding change
still read).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

JSON_SCHEMA = "https://json-schema.org/draft/2020-12/schema"
SCHEMA_ENCODING = "jsonschema"

_dumps = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def _json_encode(message: dict[str, Any]) -> bytes:
    return _dumps(message).encode()


# message encoding name (as MCAP writes it) -> (encode, decode)
ENCODINGS: dict[str, tuple[Callable[[dict[str, Any]], bytes], Callable[[bytes], Any]]] = {
    "json": (_json_encode, json.loads),
}


def decode(encoding: str, data: bytes) -> Any:
    """A message as the file wrote it; ValueError when it cannot be read."""
    codec = ENCODINGS.get(encoding)
    if codec is None:
        raise ValueError(f"unknown message encoding {encoding!r}")
    return codec[1](data)


@dataclass(frozen=True)
class Channel:
    """One topic of a recording (``{i}`` in it stands for a device index), its schema and
    message encoding."""

    topic: str
    schema: dict[str, Any]
    encoding: str = "json"

    @property
    def title(self) -> str:
        return self.schema["title"]

    @property
    def per_device(self) -> bool:
        return "{i}" in self.topic

    def topic_of(self, device: int | None = None) -> str:
        return self.topic.format(i=device)

    def matches(self, topic: str) -> bool:
        head, sep, tail = self.topic.partition("{i}")
        if not sep:
            return topic == self.topic
        mid = topic[len(head):len(topic) - len(tail)]
        return topic.startswith(head) and topic.endswith(tail) and mid.isdigit()

    def schema_data(self) -> bytes:
        return json.dumps(self.schema).encode()

    def encode(self, message: dict[str, Any]) -> bytes:
        return ENCODINGS[self.encoding][0](message)

    def decode(self, data: bytes) -> Any:
        return decode(self.encoding, data)


# -- schema building blocks -------------------------------------------------------------------
VEC3 = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
VEC4 = {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4}
T = {"type": "number", "description": "seconds since the session started"}
TICK = {"type": "integer", "description": "loop tick"}
INT = {"type": "integer"}
NUMBER = {"type": "number"}
STRING = {"type": "string"}


def record(props: dict[str, Any], required: list[str] | None = None,
           **more: Any) -> dict[str, Any]:
    """An object schema with exactly these properties (``required``: all by default)."""
    return {"type": "object", "properties": props,
            "required": list(props) if required is None else required,
            "additionalProperties": False, **more}


def schema(title: str, props: dict[str, Any], required: list[str]) -> dict[str, Any]:
    """A channel's top-level schema."""
    return {"$schema": JSON_SCHEMA, "title": title, **record(props, required)}


# -- values -------------------------------------------------------------------------------------
def jsonable(v: Any) -> Any:
    """Plain JSON values: arrays to lists, numpy scalars to Python, NaN/inf to their names
    (JSON has none; the text stays readable)."""
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [jsonable(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return v
