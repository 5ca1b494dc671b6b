"""Settings declared once: a dataclass field says its default, range, unit and meaning
(:func:`setting`), and :func:`read_settings` reads a TOML table into that dataclass from the
declarations alone, with the range checks and one-line errors of
:class:`~common.configfile.Section`.

A setting stored in radians is written in degrees in the file, under its name plus ``_deg``
(``degrees=True``; its range is in degrees). A dataclass may define ``check(self, sec)`` for
what involves several settings; it raises ``sec.error(key, why)``.
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass, field, fields, replace
from typing import Any, TypeVar

from common.configfile import Section

C = TypeVar("C")


@dataclass(frozen=True)
class Setting:
    """What a setting's field declares besides its default."""

    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    unit: str = ""
    doc: str = ""
    degrees: bool = False
    choices: tuple[str, ...] | None = None

    def key(self, name: str) -> str:
        return f"{name}_deg" if self.degrees else name


def setting(default: Any, *, min: float | None = None, max: float | None = None,
            min_exclusive: bool = False, unit: str = "", doc: str = "", degrees: bool = False,
            choices: tuple[str, ...] | None = None) -> Any:
    """A dataclass field that is a setting of a config table."""
    meta = Setting(min, max, min_exclusive, unit, doc, degrees, choices)
    return field(default=default, metadata={"setting": meta})


def settings_of(cls: type) -> list[tuple[str, Any, Setting]]:
    """(field name, type, declaration) of each setting of a dataclass, in order."""
    hints = typing.get_type_hints(cls)
    return [(f.name, hints[f.name], f.metadata["setting"]) for f in fields(cls)
            if "setting" in f.metadata]


def file_keys(cls: type) -> list[str]:
    """The keys a table of ``cls`` has in a file."""
    return [s.key(name) for name, _, s in settings_of(cls)]


def read_settings(cls: type[C], sec: Section, base: C | None = None, *,
                  strict: bool = True) -> C:
    """The table ``sec`` as a ``cls``; keys it lacks keep ``base``'s values (the declared
    defaults if None). Unknown keys are refused unless ``strict`` is False (a table that
    more than one dataclass reads: the caller checks it after the last)."""
    base = cls() if base is None else base
    values = {name: _read(sec, name, hint, s, getattr(base, name))
              for name, hint, s in settings_of(cls)}
    out = replace(base, **values)
    check = getattr(out, "check", None)
    if check is not None:
        check(sec)
    if strict:
        sec.check_unknown()
    return out


def _read(sec: Section, name: str, hint: Any, s: Setting, default: Any) -> Any:
    key = s.key(name)
    if hint is bool:
        return sec.bool(key, default)
    if hint is int:
        return sec.int(key, default, min=s.min, max=s.max)
    if hint is str:
        return sec.str(key, default, choices=s.choices)
    if hint is float:
        if s.degrees:  # a key left out keeps the default exactly (no round trip)
            deg = sec.float(key, math.degrees(default), min=s.min, max=s.max,
                            min_exclusive=s.min_exclusive)
            return math.radians(deg) if sec.has(key) else default
        return sec.float(key, default, min=s.min, max=s.max, min_exclusive=s.min_exclusive)
    if typing.get_origin(hint) is tuple:
        return sec.vector(key, len(typing.get_args(hint)), list(default))
    raise TypeError(f"{name}: no reader for settings of type {hint!r}")
