"""Checks that any recording test can run: every message of every channel against the schema
the channel module owns (and that the file carries), also in a file cut short."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
from mcap.records import Channel, Message, Schema

from interact.channels import SCHEMA_ENCODING, channel_of
from interact.recorder import iter_records


def validate_recording(path: Path) -> dict[str, int]:
    """Validate every message of ``path`` against its channel's schema; messages per topic."""
    counts: dict[str, int] = {}
    channels: dict[int, tuple[str, object, jsonschema.Draft202012Validator]] = {}
    for rec, cut in iter_records(path):
        if cut:
            break
        if isinstance(rec, Channel):
            ours = channel_of(rec.topic)
            assert rec.message_encoding == ours.encoding, rec.topic
            jsonschema.Draft202012Validator.check_schema(ours.schema)
            channels[rec.id] = (rec.topic, ours, jsonschema.Draft202012Validator(ours.schema))
        elif isinstance(rec, Message):
            topic, ours, validator = channels[rec.channel_id]
            errors = sorted(validator.iter_errors(ours.decode(rec.data)), key=str)
            assert not errors, f"{topic} message {counts.get(topic, 0)}: {errors[0].message} " \
                               f"at {list(errors[0].absolute_path)}"
            counts[topic] = counts.get(topic, 0) + 1
    return counts


def schemas_in_file(path: Path) -> dict[str, dict]:
    """Topic -> the JSON schema the file carries for it."""
    schemas: dict[int, Schema] = {}
    out = {}
    for rec, cut in iter_records(path):
        if cut:
            break
        if isinstance(rec, Schema):
            assert rec.encoding == SCHEMA_ENCODING
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            out[rec.topic] = json.loads(schemas[rec.schema_id].data)
    return out
