"""TOML configuration files: loading and validated reading, with errors that name the place.

Every config reader in the project goes through :class:`Section`, so a bad value reads as
``configs/paper.toml: [character] mass = -3: must be > 0`` wherever it occurs.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterator
from importlib import resources
from pathlib import Path
from typing import Any

from common.errors import ConfigError
from common.paths import MiB, read_bounded

CONFIG_DIR = Path(str(resources.files("configs")))
"""The shipped default configs: ``configs/`` of the repository, installed as package data."""


_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def parse_bool(value: Any) -> bool:
    """A flag as TOML gives it (true/false) or as a URL's text does (1/0, true/false, yes/no,
    on/off, any case); ValueError for anything else."""
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.lower() in _TRUE + _FALSE:
        return value.lower() in _TRUE
    raise ValueError(f"{value!r} is not true or false")


def resolve_config(path: str | Path | None, default: str) -> Path:
    """``path`` if given, else ``configs/<default>``; a missing file is a ConfigError."""
    p = Path(path) if path is not None else CONFIG_DIR / default
    if not p.is_file():
        raise ConfigError(f"{p}: config file not found")
    return p


MAX_CONFIG_BYTES = 16 * MiB  # the largest shipped config (a keyframe set) is ~20 kB


def load_toml(path: str | Path) -> Section:
    """Parse a TOML file into a root :class:`Section`; syntax errors name the file and line.
    At most :data:`MAX_CONFIG_BYTES` are read (``file=/dev/zero`` is an error, not a hang)."""
    p = Path(path)
    try:
        data = tomllib.loads(read_bounded(p, MAX_CONFIG_BYTES).decode("utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{p}: config file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror}") from None
    return Section(data, str(p), "")


def parse_toml_text(text: str, origin: str) -> Section:
    """Parse TOML given as a string (a config embedded elsewhere, e.g. in a recording)."""
    try:
        return Section(tomllib.loads(text), origin, "")
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{origin}: not valid TOML: {exc}") from None


class Section:
    """A TOML table with typed, range-checked getters and a record of the keys read.

    Call :meth:`check_unknown` after reading to refuse keys that nothing consumed (typos).
    """

    def __init__(self, data: dict[str, Any], origin: str, name: str) -> None:
        self.data = data
        self.origin = origin
        self.name = name
        self._read: set[str] = set()

    def where(self, key: str | None = None) -> str:
        table = f"[{self.name}]" if self.name else "(top level)"
        return f"{self.origin}: {table}" + (f" {key}" if key else "")

    def error(self, key: str, message: str) -> ConfigError:
        value = self.data.get(key)
        shown = f" = {value!r}" if key in self.data else ""
        return ConfigError(f"{self.where(key)}{shown}: {message}")

    def has(self, key: str) -> bool:
        return key in self.data

    def _get(self, key: str, default: Any) -> Any:
        self._read.add(key)
        if key not in self.data:
            if default is _REQUIRED:
                raise ConfigError(f"{self.where(key)}: required key is missing")
            return default
        return self.data[key]

    def float(
        self,
        key: str,
        default: Any = None,
        *,
        min: float | None = None,
        max: float | None = None,
        min_exclusive: bool = False,
    ) -> float:
        value = self._get(key, _REQUIRED if default is None else default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, "must be a number")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, "must be finite")
        if min is not None and (value < min or (min_exclusive and value == min)):
            raise self.error(key, f"must be {'>' if min_exclusive else '>='} {min:g}")
        if max is not None and value > max:
            raise self.error(key, f"must be <= {max:g}")
        return value

    def int(self, key: str, default: Any = None, *, min: int | None = None,
            max: int | None = None) -> int:
        value = self._get(key, _REQUIRED if default is None else default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, "must be an integer")
        if min is not None and value < min:
            raise self.error(key, f"must be >= {min}")
        if max is not None and value > max:
            raise self.error(key, f"must be <= {max}")
        return value

    def bool(self, key: str, default: Any = None) -> bool:
        value = self._get(key, _REQUIRED if default is None else default)
        if not isinstance(value, bool):
            raise self.error(key, "must be true or false")
        return value

    def str(self, key: str, default: Any = None, *, choices: tuple[str, ...] | None = None) -> str:
        value = self._get(key, _REQUIRED if default is None else default)
        if not isinstance(value, str):
            raise self.error(key, "must be a string")
        if choices is not None and value not in choices:
            raise self.error(key, f"must be one of {', '.join(choices)}")
        return value

    def vector(self, key: str, length: int, default: Any = None) -> tuple[float, ...]:
        value = self._get(key, _REQUIRED if default is None else default)
        if (
            not isinstance(value, list | tuple)
            or len(value) != length
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
            or not all(math.isfinite(v) for v in value)
        ):
            raise self.error(key, f"must be a list of {length} finite numbers")
        return tuple(float(v) for v in value)

    def table(self, key: str, *, required: bool = False) -> Section:
        self._read.add(key)
        value = self.data.get(key, None)
        if value is None:
            if required:
                raise ConfigError(f"{self.where(key)}: required table is missing")
            value = {}
        if not isinstance(value, dict):
            raise self.error(key, "must be a table")
        return Section(value, self.origin, f"{self.name}.{key}" if self.name else key)

    def tables(self, key: str) -> list[Section]:
        """An array of tables (``[[key]]``), each as a Section named ``key[i]``."""
        self._read.add(key)
        value = self.data.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, "must be an array of tables")
        prefix = f"{self.name}.{key}" if self.name else key
        return [Section(v, self.origin, f"{prefix}[{i}]") for i, v in enumerate(value)]

    def keys(self) -> Iterator[str]:
        return iter(self.data)

    def check_unknown(self) -> None:
        unknown = sorted(set(self.data) - self._read)
        if unknown:
            raise ConfigError(f"{self.where(unknown[0])}: unknown key")


_REQUIRED = object()
