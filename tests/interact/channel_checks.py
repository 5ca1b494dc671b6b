"""Checks that any recording test can run: every message of every channel against the schema
the channel module owns (and that the file carries), also in a file cut short (a batch of
rows counts each message it holds); and a recording's inputs run again into a new file."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
from mcap.records import Channel, Message, Schema

from interact.channels import SCHEMA_ENCODING, channel_of
from interact.channels.base import JSON, ROWS_KEY
from interact.recorder import Recording, iter_records, read_recording
from interact.replay import plan_from_mcap
from interact.session import run_session
from interact.session_config import SessionOptions


def validate_recording(path: Path) -> dict[str, int]:
    """Validate every message of ``path`` against its channel's schema; messages per topic.
    A channel is written in its own encoding, or (a file from before the rows) JSON."""
    counts: dict[str, int] = {}
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple] = {}
    for rec, cut in iter_records(path):
        if cut:
            break
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            ours = channel_of(rec.topic)
            assert rec.message_encoding in (ours.encoding, JSON), rec.topic
            jsonschema.Draft202012Validator.check_schema(ours.schema)
            channels[rec.id] = (rec, ours, jsonschema.Draft202012Validator(ours.schema))
        elif isinstance(rec, Message):
            ch, ours, validator = channels[rec.channel_id]
            for m in ours.messages(ch.message_encoding, rec.data, schemas[ch.schema_id].data):
                errors = sorted(validator.iter_errors(m), key=str)
                assert not errors, f"{ch.topic} message {counts.get(ch.topic, 0)}: " \
                                   f"{errors[0].message} at {list(errors[0].absolute_path)}"
                counts[ch.topic] = counts.get(ch.topic, 0) + 1
    return counts


def schemas_in_file(path: Path) -> dict[str, dict]:
    """Topic -> the JSON schema the file carries for it (without its row layout)."""
    schemas: dict[int, Schema] = {}
    out = {}
    for rec, cut in iter_records(path):
        if cut:
            break
        if isinstance(rec, Schema):
            assert rec.encoding == SCHEMA_ENCODING
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            schema = json.loads(schemas[rec.schema_id].data)
            schema.pop(ROWS_KEY, None)
            out[rec.topic] = schema
    return out


def rerecorded(path: Path, out: Path) -> Recording:
    """The recording at ``path`` replayed as fast as possible on the simulated clock (its
    config, devices, ticks and commands) and recorded again to ``out``."""
    plan = plan_from_mcap(path)
    run_session(SessionOptions(sim=plan.cfg, n_characters=plan.n_characters,
                               devices=plan.devices, clock="sim", speed=None,
                               max_ticks=plan.ticks, record=str(out),
                               commands_at=plan.commands_at))
    return read_recording(out)
