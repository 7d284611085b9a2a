"""A TOML table that knows its file and key path: typed reads that raise one clear ConfigError.

Every error names the file, the key path (array indices from 0) and what is allowed, e.g.
``paper-1.toml: tasks[1].frame: must be a string, got 3``. Used by ``scenario.py``.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

from controller.errors import ConfigError

#: What a name (task, contact, weight set) may look like.
NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
#: Default meaning "this key is required".
MISSING: Any = object()


def read_toml(path: Path) -> Table:
    """Parse a TOML file into a :class:`Table`; a missing file or a syntax error is a ConfigError."""
    source = str(path)
    try:
        with path.open("rb") as file:
            return Table(tomllib.load(file), source)
    except FileNotFoundError:
        raise ConfigError(source, "", "no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, "", f"invalid TOML: {exc}") from None


def join_key(path: str, key: str) -> str:
    """``path.key``, quoting a key that is not a plain name."""
    shown = key if NAME_RE.match(key) else f'"{key}"'
    return f"{path}.{shown}" if path else shown


def listing(values: Iterable[str]) -> str:
    """Sorted, comma-separated choices for an error message."""
    return ", ".join(sorted(values)) or "(none)"


class Table:
    """A TOML table with its file and key path, reading typed values or raising ConfigError."""

    def __init__(self, data: Mapping[str, Any], source: str, path: str = "") -> None:
        self.data, self.source, self.path = data, source, path

    def error(self, key: str | None, message: str) -> ConfigError:
        return ConfigError(self.source, self.path if key is None else join_key(self.path, key), message)

    def only(self, allowed: Collection[str], what: str = "key") -> None:
        for key in self.data:
            if key not in allowed:
                raise self.error(key, f"unknown {what} {key!r}; allowed {what}s are: {listing(allowed)}")

    def _get(self, key: str, default: Any) -> Any:
        if key in self.data:
            return self.data[key]
        if default is MISSING:
            raise self.error(key, "missing required key")
        return default

    def string(self, key: str, default: Any = MISSING, allowed: Sequence[str] = ()) -> str:
        value = self._get(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {value!r}")
        if allowed and value not in allowed:
            raise self.error(key, f"unknown value {value!r}; allowed values are: {', '.join(allowed)}")
        return value

    def name(self, key: str, default: Any = MISSING) -> str:
        value = self.string(key, default)
        if not NAME_RE.match(value):
            raise self.error(key, f"{value!r} is not a name: use letters, digits, '_' or '-'")
        return value

    def boolean(self, key: str, default: Any = MISSING) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {value!r}")
        return value

    def integer(self, key: str, default: Any = MISSING, lo: int = 1) -> int:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, got {value!r}")
        if value < lo:
            raise self.error(key, f"must be ≥ {lo}, got {value}")
        return value

    def number(self, key: str, default: Any = MISSING, **bounds: float) -> float:
        return finite_number(self._get(key, default), partial(self.error, key), **bounds)

    def optional_number(self, key: str, **bounds: float) -> float | None:
        return None if key not in self.data else self.number(key, **bounds)

    def interval(self, key: str, default: Any = MISSING, **bounds: float) -> tuple[float, float]:
        lo, hi = self.vector(key, 2, default, **bounds)
        if not lo < hi:
            raise self.error(key, f"must be [lo, hi] with lo < hi, got [{lo}, {hi}]")
        return lo, hi

    def vector(self, key: str, size: int, default: Any = MISSING, **bounds: float) -> tuple[float, ...]:
        value = self._get(key, default)
        if not isinstance(value, list | tuple) or len(value) != size:
            raise self.error(key, f"must be an array of {size} numbers, got {value!r}")
        return tuple(
            finite_number(v, partial(self.error, f"{key}[{i}]"), **bounds) for i, v in enumerate(value)
        )

    def table(self, key: str) -> Table:
        value = self._get(key, {})
        if not isinstance(value, dict):
            raise self.error(key, f"must be a table, got {value!r}")
        return Table(value, self.source, join_key(self.path, key))

    def tables(self, key: str) -> list[Table]:
        value = self._get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, f"must be an array of tables ([[{key}]]), got {value!r}")
        return [Table(v, self.source, f"{join_key(self.path, key)}[{i}]") for i, v in enumerate(value)]


def finite_number(
    value: Any,
    error: Callable[[str], ConfigError],
    gt: float = -math.inf,
    ge: float = -math.inf,
    lt: float = math.inf,
    le: float = math.inf,
) -> float:
    """A finite float within the bounds (``gt`` < x, ``ge`` ≤ x, x < ``lt``, x ≤ ``le``), else ``error``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise error(f"must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise error(f"must be a finite number, got {value!r}")
    if not (gt < number and ge <= number and number < lt and number <= le):
        lower = f"> {gt:g}" if gt > -math.inf else f"≥ {ge:g}" if ge > -math.inf else ""
        upper = f"< {lt:g}" if lt < math.inf else f"≤ {le:g}" if le < math.inf else ""
        raise error(f"must be {' and '.join(p for p in (lower, upper) if p)}, got {number:g}")
    return number
