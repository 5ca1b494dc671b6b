"""A recording as CSV files, one per channel, for spreadsheets and scripts.

Each message becomes a row; nested objects are flattened with dots (``extras.status``), and
3- and 4-vectors get ``.x .y .z`` / ``.w .x .y .z`` columns. A channel whose messages list
several items (``characters``, ``routes``) gets one row per item, with the message's own
fields (``t``, ``tick``) repeated; ``/characters/state`` thus has one row per character per
sample. The columns are the union over the channel's messages, in first-seen order.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from common.errors import UserError
from interact.recorder import Recording

_AXES = {3: ("x", "y", "z"), 4: ("w", "x", "y", "z")}
_ITEM_LISTS = ("characters", "routes", "devices")


def flatten(obj: Any, prefix: str = "", out: dict[str, Any] | None = None) -> dict[str, Any]:
    out = {} if out is None else out
    if isinstance(obj, dict):
        for k, v in obj.items():
            flatten(v, f"{prefix}.{k}" if prefix else str(k), out)
    elif isinstance(obj, list) and obj and all(isinstance(v, int | float) for v in obj) \
            and len(obj) in _AXES:
        for a, v in zip(_AXES[len(obj)], obj, strict=True):
            out[f"{prefix}.{a}"] = v
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            flatten(v, f"{prefix}.{i}", out)
    else:
        out[prefix] = obj
    return out


def rows_of(message: dict[str, Any]) -> list[dict[str, Any]]:
    """One row, or one row per item of the message's item list."""
    key = next((k for k in _ITEM_LISTS if isinstance(message.get(k), list)
                and message[k] and all(isinstance(v, dict) for v in message[k])), None)
    if key is None:
        return [flatten(message)]
    head = flatten({k: v for k, v in message.items() if k != key})
    return [{**head, **flatten(item, key[:-1] if key.endswith("s") else key)}
            for item in message[key]]


def file_name(topic: str) -> str:
    return topic.strip("/").replace("/", "_") + ".csv"


def export_csv(rec: Recording, out_dir: str | Path) -> list[tuple[Path, int]]:
    """Write one CSV per channel with messages; returns (path, rows) for each."""
    d = Path(out_dir)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--csv {d}: cannot create: {exc.strerror or exc}") from None
    written = []
    for topic, msgs in rec.messages.items():
        if not msgs:
            continue
        rows: list[dict[str, Any]] = []
        columns: dict[str, None] = {"log_time_ns": None}
        for log, _pub, obj in msgs:
            for row in rows_of(obj):
                row = {"log_time_ns": log, **row}
                columns.update(dict.fromkeys(row))
                rows.append(row)
        path = d / file_name(topic)
        try:
            with path.open("w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(columns), extrasaction="ignore")
                w.writeheader()
                w.writerows(rows)
        except OSError as exc:
            raise UserError(f"{path}: cannot write: {exc.strerror or exc}") from None
        written.append((path, len(rows)))
    return written
