"""Typed access to a parsed TOML file: each getter checks one field and, when it is missing or
malformed, raises the caller's error naming the file, the field and what was expected.

Shared by the scene loader (scene.toml) and the simulator (recipes). Fields are named by their
dotted path, list items by index: `object.markers[2].color`. Every field a getter is asked for
is recorded, so that once a file is read `refuse_unknown` finds the keys no reader knows (a
typo, a field of another section) without a second schema to keep in step.
"""

from __future__ import annotations

import difflib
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
        self.known: dict[str, set[str]] = {}
        """The keys asked for, by the path of their table (`""` the top level)."""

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
        self.known.setdefault(where, set()).add(key)
        found = table.get(key, MISSING)
        if found is MISSING and default is not MISSING:
            return default
        if found is MISSING and (spelt := _close_matches(key, table)):
            hint = f"{expected}, found nothing; is {spelt} a misspelling of '{key}'?"
            raise self.fail(join(where, key), hint)
        if found is MISSING or not ok(found):
            raise self.fail(join(where, key), expected, found)
        return found

    def refuse_unknown(self, data: Mapping[str, Any], free: tuple[str, ...] = ()) -> None:
        """Raise the error for the first table of `data` holding a key no getter asked for at
        its path (tables inside arrays at `path[i]`), naming the valid keys and the likely
        intended ones; the tables at the paths `free` are not looked into."""
        for where, table in _tables(data, "", free):
            valid = self.known.get(where, set())
            unknown = sorted(set(table) - valid)
            if not unknown:
                continue
            place = "" if where else " at the top level"
            found = f"{unknown}{_guesses(unknown, valid)}"
            raise self.fail(
                where or unknown[0], f"only fields among {sorted(valid)}{place}, found {found}"
            )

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


def _tables(
    data: Mapping[str, Any], where: str, free: tuple[str, ...]
) -> list[tuple[str, Mapping[str, Any]]]:
    """`data` and every table inside it, with their paths, outermost first; the tables at the
    paths `free` and their contents are left out."""
    if where in free:
        return []
    found = [(where, data)]
    for key, value in data.items():
        items = [(join(where, key), value)] if isinstance(value, Mapping) else []
        if isinstance(value, list):
            items = [(f"{join(where, key)}[{i}]", v) for i, v in enumerate(value)]
        for path, item in items:
            if isinstance(item, Mapping):
                found += _tables(item, path, free)
    return found


def _close_matches(key: str, candidates: Any) -> str:
    """The candidates spelt like `key`, quoted and joined by ' or ' (empty when none)."""
    names = [name for name in candidates if isinstance(name, str) and name != key]
    return " or ".join(f"'{name}'" for name in difflib.get_close_matches(key, names, n=2))


def _guesses(unknown: list[str], valid: set[str]) -> str:
    """The hint naming the valid keys spelt like the unknown ones, `; did you mean ...?` (empty
    when none is)."""
    hints = {key: spelt for key in unknown if (spelt := _close_matches(key, valid))}
    if not hints:
        return ""
    if len(unknown) == 1:
        return f"; did you mean {hints[unknown[0]]}?"
    return "; did you mean " + ", ".join(f"{s} for '{k}'" for k, s in hints.items()) + "?"
