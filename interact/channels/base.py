"""What every channel shares: the :class:`Channel` record, the schema building blocks, and the
message encodings (the one place where bytes are chosen).

Two encodings. The loop's channels at tick rate (samples, applied forces, feedback, state)
are written as batches of fixed-layout binary rows (:class:`Rows`, MCAP message encoding
``interact-rows``): per tick the loop only appends a tuple, and every ``batch_ms`` (10 ms)
the recorder packs each channel's rows in one message, so no JSON is encoded per message
per tick. The layout is published in the file: each such channel's schema (JSON Schema of
one decoded message, what replay, export and the tests see) carries ``x-interact-rows``,
the rows' fields in order (name, little-endian numpy type, shape). A batch is

    u32 n (little-endian) | n rows, packed (numpy.frombuffer(data[4:], layout)) | side

where ``side``, when present, is a UTF-8 JSON array of the values that do not fit a fixed
row (a sample's driver extras; a row names its entry by index, -1 for none). The rare
channels (events, loop status) stay JSON, one message each. The reader decodes by the
encoding the file names, with the layout the file publishes, so files written before
(JSON only, ``interact-session/1``) still read.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

JSON_SCHEMA = "https://json-schema.org/draft/2020-12/schema"
SCHEMA_ENCODING = "jsonschema"
JSON = "json"
ROWS_ENCODING = "interact-rows"
ROWS_KEY = "x-interact-rows"
_STRUCT = {"i8": "q", "i4": "i", "u1": "B", "f8": "d"}  # the row types and their struct codes

_dumps = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def _json_encode(message: dict[str, Any]) -> bytes:
    return _dumps(message).encode()


# message encoding name (as MCAP writes it) -> (encode, decode)
ENCODINGS: dict[str, tuple[Callable[[dict[str, Any]], bytes], Callable[[bytes], Any]]] = {
    JSON: (_json_encode, json.loads),
}


def decode(encoding: str, data: bytes) -> Any:
    """A JSON-encoded message as the file wrote it; ValueError when it cannot be read."""
    codec = ENCODINGS.get(encoding)
    if codec is None:
        raise ValueError(f"unknown message encoding {encoding!r}")
    return codec[1](data)


class Rows:
    """A binary row layout: ``fields`` are (name, numpy type such as ``i8``/``f8``/``u1``,
    shape), packed little-endian in this order."""

    def __init__(self, fields: Sequence[tuple[str, str, tuple[int, ...]]]) -> None:
        self.fields = [(n, t, tuple(sh)) for n, t, sh in fields]
        self.dtype = np.dtype([(n, "<" + t, sh) for n, t, sh in self.fields])
        # the same packed layout for a flat tuple of scalars (what the loop appends)
        self.struct = struct.Struct("<" + "".join(_STRUCT[t] * int(np.prod(sh))
                                                  for _, t, sh in self.fields))
        assert self.struct.size == self.dtype.itemsize

    def describe(self) -> dict[str, Any]:
        return {"byte_order": "little", "header": "u32 row count",
                "side": "optional UTF-8 JSON array after the rows",
                "fields": [{"name": n, "type": t, "shape": list(sh)}
                           for n, t, sh in self.fields]}

    @classmethod
    def from_description(cls, d: dict[str, Any]) -> Rows:
        return cls([(f["name"], f["type"], tuple(f["shape"])) for f in d["fields"]])

    def pack(self, rows: Sequence[Any], side: Sequence[Any] = ()) -> bytes:
        """``rows``: flat tuples of scalars in field order (a shaped field's values one by
        one), or structured arrays of this layout."""
        if len(rows) and isinstance(rows[0], np.ndarray):  # their bytes joined: numpy's
            # concatenate of packed structured arrays takes ~6 us an array, tobytes ~0.2
            n, body = sum(len(a) for a in rows), b"".join([a.tobytes() for a in rows])
        else:
            pack = self.struct.pack
            n, body = len(rows), b"".join([pack(*r) for r in rows])
        return struct.pack("<I", n) + body + (_dumps(list(side)).encode() if side else b"")

    def unpack(self, data: bytes) -> tuple[np.ndarray, list[Any]]:
        if len(data) < 4:
            raise ValueError("a row batch shorter than its header")
        (n,) = struct.unpack_from("<I", data)
        end = 4 + n * self.dtype.itemsize
        if len(data) < end:
            raise ValueError("a row batch shorter than its rows")
        arr = np.frombuffer(data, self.dtype, n, 4)
        side = json.loads(data[end:]) if len(data) > end else []
        return arr, side


@dataclass(frozen=True)
class Channel:
    """One topic of a recording (``{i}`` in it stands for a device index), its schema and
    message encoding: JSON, or binary rows (``rows`` and the channel's ``from_rows``, which
    turns a decoded batch back into its messages)."""

    topic: str
    schema: dict[str, Any]
    rows: Rows | None = None
    from_rows: Callable[[np.ndarray, list[Any]], list[dict[str, Any]]] | None = None

    @property
    def encoding(self) -> str:
        return JSON if self.rows is None else ROWS_ENCODING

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
        extra = {ROWS_KEY: self.rows.describe()} if self.rows is not None else {}
        return json.dumps({**self.schema, **extra}).encode()

    def encode(self, message: dict[str, Any]) -> bytes:
        """One message as JSON (the JSON channels, and any message as its schema says)."""
        return _json_encode(message)

    def decode(self, data: bytes) -> Any:
        """One JSON message."""
        return decode(JSON, data)

    def messages(self, encoding: str, data: bytes, schema_data: bytes | None) -> list[Any]:
        """The messages in one MCAP message of this channel, by the encoding and (for rows)
        the layout the file names; ValueError when they cannot be read."""
        if encoding != ROWS_ENCODING:
            return [decode(encoding, data)]
        if self.from_rows is None or not schema_data:
            raise ValueError(f"{self.topic}: rows without a layout")
        try:
            layout = Rows.from_description(json.loads(schema_data)[ROWS_KEY])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{self.topic}: bad row layout: {exc}") from None
        arr, side = layout.unpack(data)
        return self.from_rows(arr, side)


def nan_none(x: float) -> float | None:
    """A float row field where NaN stands for None."""
    return None if math.isnan(x) else x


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
