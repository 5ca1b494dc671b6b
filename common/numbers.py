"""Numbers read from text (CSV cells, URL options): decimal literals only.

Python's ``float`` also takes ``1_0`` (as 10), non-ASCII digits and surrounding blanks; a
log that says ``1_0`` is a typo, not ten. These readers accept what a CSV writer or a person
writes: an optional sign, digits with an optional point and exponent, ``inf`` and ``nan``
(which callers refuse where a value must be finite).
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

_LITERAL = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:inf|infinity|nan)"
_NUMBER = re.compile(_LITERAL, re.IGNORECASE | re.ASCII)
_COLUMN = re.compile(rf"(?:[ \t]*(?:{_LITERAL})[ \t]*\n)*", re.IGNORECASE | re.ASCII)


def parse_float(text: str) -> float:
    """``text`` (blanks around it allowed) as a float; ValueError if it is not a decimal
    literal."""
    s = text.strip()
    if not _NUMBER.fullmatch(s):
        raise ValueError(f"{text!r} is not a number")
    return float(s)


def parse_floats(values: Sequence[str]) -> np.ndarray:
    """A column of cells as floats (numpy converts, one regex pass over the joined column
    checks); a bad cell is a ValueError with its index in ``args[1]``."""
    try:
        out = np.asarray(values, dtype=float)
        ok = _COLUMN.fullmatch("\n".join(values) + "\n") is not None
    except ValueError:
        ok = False
    if ok:
        return out
    bad = next(i for i, v in enumerate(values) if not _NUMBER.fullmatch(v.strip()))
    raise ValueError(f"{values[bad]!r} is not a number", bad)
