"""Typed access to a parsed TOML file: each getter checks one field and, when it is missing or
malformed, raises the caller's error naming the file, the field and what was expected.

Shared by the scene loader (scene.toml) and the simulator (recipes). Fields are named by their
dotted path, list items by index: `object.markers[2].color`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

MISSING: Any = object()
"""The default of a getter whose field is required; as `found`, a field that is absent."""

UNSHOWN: Any = object()
"""As `found`, nothing worth showing (the error says only what was expected)."""

ErrorFactory = Callable[[Path, str, str], Exception]
"""Builds the error for (file, field, "what was expected, found what")."""


def join(where: str, key: str) -> str:
    """The dotted path of `key` inside the table at `where`."""
    return f"{where}.{key}" if where else key


def is_number(value: Any) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


class TomlFields:
    """Getters for one parsed TOML file."""

    def __init__(self, file: Path, error: ErrorFactory) -> None:
        self.file = Path(file)
        self.error = error

    def fail(self, field: str, expected: str, found: Any = UNSHOWN) -> Exception:
        """The error for `field`: `expected` is what it should be, `found` what it is."""
        if found is UNSHOWN:
            return self.error(self.file, field, expected)
        shown = "nothing" if found is MISSING else repr(found)
        return self.error(self.file, field, f"{expected}, found {shown}")

    def value(
        self,
        table: Mapping[str, Any],
        key: str,
        where: str,
        expected: str,
        ok: Callable[[Any], bool],
        default: Any = MISSING,
    ) -> Any:
        """`table[key]` when `ok` accepts it; `default` when absent (if given)."""
        found = table.get(key, MISSING)
        if found is MISSING and default is not MISSING:
            return default
        if found is MISSING or not ok(found):
            raise self.fail(join(where, key), expected, found)
        return found

    def table(
        self, table: Mapping[str, Any], key: str, where: str = "", default: Any = MISSING
    ) -> Any:
        """A sub-table."""
        return self.value(table, key, where, "a table", lambda v: isinstance(v, Mapping), default)

    def tables(
        self,
        table: Mapping[str, Any],
        key: str,
        where: str = "",
        minimum: int = 1,
        default: Any = MISSING,
    ) -> Any:
        """An array of at least `minimum` tables."""
        return self.value(
            table,
            key,
            where,
            f"an array of at least {minimum} tables",
            lambda v: (
                isinstance(v, list)
                and len(v) >= minimum
                and all(isinstance(item, Mapping) for item in v)
            ),
            default,
        )

    def number(
        self,
        table: Mapping[str, Any],
        key: str,
        where: str = "",
        default: Any = MISSING,
        low: float = -math.inf,
        high: float = math.inf,
        positive: bool = False,
    ) -> float:
        """A finite number in [low, high], above 0 when `positive`."""
        expected = "a positive number" if positive else f"a number in [{low}, {high}]"
        return float(
            self.value(
                table,
                key,
                where,
                expected,
                lambda v: is_number(v) and low <= v <= high and (v > 0 or not positive),
                default,
            )
        )

    def integer(
        self,
        table: Mapping[str, Any],
        key: str,
        where: str = "",
        default: Any = MISSING,
        low: int = 0,
    ) -> int:
        """An integer of at least `low`."""
        return int(
            self.value(
                table,
                key,
                where,
                f"an integer >= {low}",
                lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= low,
                default,
            )
        )

    def string(
        self,
        table: Mapping[str, Any],
        key: str,
        where: str = "",
        default: Any = MISSING,
        choices: tuple[str, ...] = (),
    ) -> str:
        """A non-empty string, one of `choices` when given."""
        expected = f"one of {list(choices)}" if choices else "a non-empty string"
        return self.value(
            table,
            key,
            where,
            expected,
            lambda v: isinstance(v, str) and v.strip() != "" and (not choices or v in choices),
            default,
        )

    def vector(
        self,
        table: Mapping[str, Any],
        key: str,
        where: str,
        length: int | None,
        default: Any = MISSING,
    ) -> Any:
        """An array of `length` numbers (any length when None), as a tuple of floats."""
        expected = f"an array of {length} numbers" if length else "an array of numbers"
        found = self.value(
            table,
            key,
            where,
            expected,
            lambda v: (
                isinstance(v, list | tuple)
                and all(map(is_number, v))
                and (length is None or len(v) == length)
            ),
            default,
        )
        return found if found is None else tuple(float(x) for x in found)

    def color(
        self, table: Mapping[str, Any], key: str, where: str = "", default: Any = MISSING
    ) -> tuple[int, int, int]:
        """An RGB colour: 3 integers from 0 to 255."""
        return tuple(
            self.value(
                table,
                key,
                where,
                "an RGB colour of 3 integers 0-255",
                lambda v: (
                    isinstance(v, list | tuple)
                    and len(v) == 3
                    and all(
                        isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255 for c in v
                    )
                ),
                default,
            )
        )
