"""The trajectory CSV: what ``interact simulate`` and ``interact replay`` write, and what
``interact pose`` and ``interact render`` read. One row per character per output sample.

After the state and the external force, :data:`CONTACT_COLUMNS` hold what the renderer's
physics overlay draws (:mod:`sim.contacts`): the floor's centre of pressure ``cop_x, cop_z``
and normal force ``floor_fn``, the stance foot ``foot_x, foot_z``, and the character's
contacts ``c<k>_x, _y, _z`` with the normal force on it there ``c<k>_fx, _fy, _fz`` (zero:
no contact). Files written before them still read: the overlay then draws the body only."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TextIO

import numpy as np

from common.errors import UserError
from common.numbers import parse_floats
from sim.contacts import CONTACT_SLOTS, Contacts
from sim.state import BEHAVIOR_NAMES, STATE_NAMES, CharacterState

CONTACT_COLUMNS = ["cop_x", "cop_z", "floor_fn", "foot_x", "foot_z"] + [
    f"c{k}_{a}" for k in range(CONTACT_SLOTS) for a in ("x", "y", "z", "fx", "fy", "fz")]
"""The columns of :meth:`sim.contacts.Contacts.flat`, in its order."""
COLUMNS = (
    "t,id,x,y,z,vx,vy,vz,theta_x,theta_y,theta_z,dtheta_x,dtheta_y,dtheta_z,state,behavior,"
    "qw,qx,qy,qz,fx,fy,fz,px,py,pz"
).split(",") + CONTACT_COLUMNS
POSITION_LIMIT = 1e6  # m: a position beyond this from the origin is a broken file, not a world
_POSITIONS = ("x", "y", "z", "px", "py", "pz", "cop_x", "cop_z", "foot_x", "foot_z",
              *(f"c{k}_{a}" for k in range(CONTACT_SLOTS) for a in "xyz"))


class TrajectoryWriter:
    """Streams rows to a CSV file as the simulation runs (nothing is held in memory)."""

    def __init__(self, out: TextIO) -> None:
        self.out = out
        out.write(",".join(COLUMNS) + "\n")

    def write(self, s: CharacterState, force: np.ndarray, point: np.ndarray,
              contacts: Contacts) -> None:
        """One row per character: its state, the external force applied to it, and its
        contacts (``World.contacts()``)."""
        head = np.column_stack([s.r, s.rdot, s.theta, s.theta_dot])
        tail = np.column_stack([s.quat, force, point, contacts.flat()])
        states = np.asarray(STATE_NAMES)[s.state]
        behaviors = np.asarray(BEHAVIOR_NAMES)[s.behavior]
        t = f"{s.time:.4f}"
        self.out.write(
            "".join(
                f"{t},{i},{_fmt(head[i])},{states[i]},{behaviors[i]},{_fmt(tail[i])}\n"
                for i in range(s.n)
            )
        )


def _fmt(values: np.ndarray) -> str:
    return ",".join(f"{v:.6g}" for v in values.tolist())


def read_trajectory(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a trajectory CSV as arrays (``state``/``behavior`` as strings). A file
    without rows, a repeated column, a cell that is not a number, a value that is not finite
    or a position beyond :data:`POSITION_LIMIT` is refused, naming its line."""
    p = Path(path)
    try:
        with p.open(newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None:
                raise UserError(f"{p}: empty file, expected a trajectory CSV header")
            twice = sorted({h for h in header if header.count(h) > 1})
            if twice:
                raise UserError(f"{p}: line 1: column {twice[0]!r} appears more than once")
            missing = [c for c in COLUMNS[:16] if c not in header]
            if missing:
                raise UserError(
                    f"{p}: not a trajectory CSV (missing columns {', '.join(missing)})"
                )
            rows = list(reader)
    except OSError as exc:
        raise UserError(f"{p}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise UserError(f"{p}: not a text file (a trajectory CSV is UTF-8 text)") from None
    if not rows:
        raise UserError(f"{p}: no rows after the header")
    cols: dict[str, list[str]] = {h: [] for h in header}
    for lineno, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise UserError(f"{p}: line {lineno}: {len(row)} fields, expected {len(header)}")
        for h, v in zip(header, row, strict=True):
            cols[h].append(v)
    out: dict[str, np.ndarray] = {}
    for h, values in cols.items():
        if h in ("state", "behavior"):
            out[h] = np.asarray(values)
            continue
        try:
            col = parse_floats(values)
        except ValueError as exc:
            bad = exc.args[1]
            raise UserError(
                f"{p}: line {bad + 2}: column {h}: {values[bad]!r} is not a number"
            ) from None
        limit = POSITION_LIMIT if h in _POSITIONS else np.inf
        wrong = ~(np.abs(col) <= limit)  # NaN too
        if wrong.any():
            bad = int(np.flatnonzero(wrong)[0])
            what = "is not finite" if not np.isfinite(col[bad]) else \
                f"is beyond {POSITION_LIMIT:g} m from the origin"
            raise UserError(f"{p}: line {bad + 2}: column {h}: {values[bad]!r} {what}")
        out[h] = col
    if not (out["id"] == np.round(out["id"])).all() or (out["id"] < 0).any():
        bad = int(np.flatnonzero((out["id"] != np.round(out["id"])) | (out["id"] < 0))[0])
        raise UserError(f"{p}: line {bad + 2}: column id: {cols['id'][bad]!r} is not a "
                        "character number")
    out["id"] = out["id"].astype(np.int64)
    return out
