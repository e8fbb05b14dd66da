"""A TOML table under validation: every error names the file and the key path."""

from __future__ import annotations

import math
import reprlib
from collections.abc import Mapping
from typing import Literal, NoReturn, overload

import numpy as np

from ..errors import ScenarioError

#: The largest magnitude of an integer read as a number (larger ones do not fit a float).
MAX_INTEGER = 2**1023


def shown(value: object) -> str:
    """``value`` as an error shows it: an integer past 20 digits by its size, a long list cut
    (``reprlib``), so that a message stays one readable line."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 64:
        try:
            return f"an integer of {len(str(abs(value)))} digits"
        except ValueError:  # past Python's 4300 digits of conversion
            return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    if isinstance(value, list) and any(isinstance(x, int) and not isinstance(x, bool)
                                       and x.bit_length() > 64 for x in value):  # fmt: skip
        return "[" + ", ".join(shown(x) for x in value[:6]) + (", ...]" if len(value) > 6 else "]")
    return reprlib.repr(value)


class Section:
    """A TOML table being validated; every error names the file and the key path."""

    def __init__(self, file: str, where: str, table: object) -> None:
        self.file, self.where = file, where
        if not isinstance(table, Mapping):
            self.fail(f"must be a table, got {type(table).__name__}")
        self.table = dict(table)

    def fail(self, message: str, key: str | None = None) -> NoReturn:
        where = f"{self.where}.{key}" if key else self.where
        raise ScenarioError(f"{self.file}: {where}: {message}")

    def only(self, *allowed: str) -> None:
        unknown = sorted(set(self.table) - set(allowed))
        if unknown:
            self.fail(f"unknown key(s) {unknown}; allowed keys: {sorted(allowed)}")

    def has(self, key: str) -> bool:
        return key in self.table

    @overload
    def sub(self, key: str) -> Section: ...
    @overload
    def sub(self, key: str, required: Literal[True]) -> Section: ...
    @overload
    def sub(self, key: str, required: bool) -> Section | None: ...

    def sub(self, key: str, required: bool = True) -> Section | None:
        if key not in self.table:
            if required:
                self.fail(f"missing section [{key}]")
            return None
        return Section(self.file, f"[{key}]" if self.where == "" else f"{self.where}.{key}",
                       self.table[key])  # fmt: skip

    def number(self, key, default=None, *, positive=False, nonneg=False, integer=False):
        value = self.table.get(key, default)
        if value is None:
            self.fail("is required", key)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(f"must be a number, got {shown(value)}", key)
        if isinstance(value, int) and abs(value) >= MAX_INTEGER:
            self.fail(f"must be finite (below 1.8e308 in magnitude), got {shown(value)}", key)
        if not math.isfinite(value):
            self.fail(f"must be finite, got {value!r}", key)
        if integer and not float(value).is_integer():
            self.fail(f"must be an integer, got {value!r}", key)
        if positive and value <= 0:
            self.fail(f"must be > 0, got {shown(value)}", key)
        if nonneg and value < 0:
            self.fail(f"must be >= 0, got {shown(value)}", key)
        return int(value) if integer else float(value)

    def string(self, key, default=None, choices=None) -> str:
        value = self.table.get(key, default)
        if not isinstance(value, str) or not value:
            self.fail(f"must be a non-empty string, got {value!r}", key)
        if choices is not None and value not in choices:
            self.fail(f"must be one of {sorted(choices)}, got {value!r}", key)
        return value

    def vector(self, key, size=None, default=None, *, positive=False, allow_scalar=False):
        value = self.table.get(key, default)
        if value is None:
            self.fail("is required", key)
        if allow_scalar and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value] * (size or 1)
        if not isinstance(value, list) or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in value
        ):
            self.fail(f"must be a list of numbers, got {shown(value)}", key)
        if any(isinstance(x, int) and abs(x) >= MAX_INTEGER for x in value):
            self.fail(f"must be finite (below 1.8e308 in magnitude), got {shown(value)}", key)
        arr = np.array(value, dtype=float)
        if size is not None and arr.size != size:
            self.fail(f"must have {size} values (one per joint or task dimension), "
                      f"got {arr.size}", key)  # fmt: skip
        if arr.size == 0:
            self.fail("must not be empty", key)
        if not np.all(np.isfinite(arr)):
            self.fail(f"must be finite, got {shown(value)}", key)
        if positive and np.any(arr <= 0):
            self.fail(f"must be > 0, got {shown(value)}", key)
        return arr

    def tables(self, key, required=True) -> list[Section]:
        value = self.table.get(key)
        if value is None:
            if required:
                self.fail(f"missing [[{key}]] entries")
            return []
        if not isinstance(value, list) or not value:
            self.fail(f"[[{key}]] must be a non-empty array of tables")
        return [Section(self.file, f"[[{key}]][{i + 1}]", t) for i, t in enumerate(value)]
