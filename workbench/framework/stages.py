"""What a stage implementation is: the record plugins register, and its parameters.

A plugin registers `StageImplementation` records; `factory(**parameters)` builds an object
with the stage's method (`track`, `calibrate`, ...). The methods' contract is stated once, in
the hook specifications (workbench/framework/hookspecs.py); the stages themselves are listed
in the stage table (workbench/framework/table.py). Parameters carry their default and unit,
so the command line, a config file or a notebook can set them; a stage declares them once, as
the `setting` fields of its settings dataclass (`parameters_of`, `settings_from`), and `lazy`
defers importing a stage's module until its object is built.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Protocol, TypeVar

ParameterValue = bool | int | float | str
T = TypeVar("T")


class Progress(Protocol):
    """Told how far long work has got: `done` of `total` steps of the work `label`."""

    def __call__(self, label: str, done: int, total: int) -> None: ...


def no_progress(label: str, done: int, total: int) -> None:
    """A Progress that shows nothing."""


@dataclass(frozen=True)
class Parameter:
    """A tunable parameter of a stage implementation; `unit` is e.g. 'px', 'm', 'deg' or ''.
    A number may declare the range it must lie in: `low` and `high` inclusive, `above`
    exclusive (`above=0`: positive); a string the `choices` it must be one of."""

    name: str
    default: ParameterValue
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    above: float | None = None
    choices: tuple[str, ...] = ()

    @property
    def expected(self) -> str:
        """What a value must be, in words: its type and declared range."""
        if self.choices:
            return f"one of {list(self.choices)}"
        kind = {int: "an integer", float: "a float", str: "a string"}.get(type(self.default))
        bounds = [f"> {self.above:g}"] if self.above is not None else []
        bounds += [f">= {self.low:g}"] if self.low is not None else []
        bounds += [f"<= {self.high:g}"] if self.high is not None else []
        return f"{kind or 'true or false'}" + (f" {' and '.join(bounds)}" if bounds else "")

    def parse(self, text: str) -> ParameterValue:
        """Convert a command-line string to this parameter's type, checked (`check`)."""
        kind = type(self.default)
        if kind is bool:
            if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(f"parameter '{self.name}' expects true or false, found '{text}'")
            return text.lower() in ("true", "1", "yes")
        try:
            value = kind(text)
        except ValueError:
            raise ValueError(
                f"parameter '{self.name}' expects {self.expected}, found '{text}'"
            ) from None
        return self.check(value)

    def check(self, value: Any) -> ParameterValue:
        """`value` (a string is parsed) as this parameter's type; a ValueError when it is of
        another type, not finite or outside the declared range."""
        if isinstance(value, str) and not isinstance(self.default, str):
            return self.parse(value)
        if not self._accepts(value):
            raise ValueError(f"parameter '{self.name}' expects {self.expected}, found {value!r}")
        return type(self.default)(value)

    def _accepts(self, value: Any) -> bool:
        """Whether `value` is of this parameter's type (an int for a float), one of its
        choices, and a finite number within its range."""
        kind = type(self.default)
        numeric = kind in (int, float) and not isinstance(value, bool)
        if not (isinstance(value, kind) or (kind is float and numeric and isinstance(value, int))):
            return False
        if self.choices and value not in self.choices:
            return False
        return kind not in (int, float) or (
            math.isfinite(value)
            and (self.above is None or value > self.above)
            and (self.low is None or value >= self.low)
            and (self.high is None or value <= self.high)
        )


PARAMETER = "parameter"
"""The metadata key of a settings field that is a stage parameter: its (unit, description)."""


def setting(
    default: ParameterValue,
    unit: str,
    description: str,
    low: float | None = None,
    high: float | None = None,
    above: float | None = None,
    choices: tuple[str, ...] = (),
) -> Any:
    """A field of a settings dataclass that its stage offers as a parameter: the default, the
    unit ('' for none), a one-line description, and the range a number must lie in or the
    choices of a string, read by `parameters_of`."""
    return field(
        default=default, metadata={PARAMETER: (unit, description, low, high, above, choices)}
    )


def parameters_of(*settings: type) -> tuple[Parameter, ...]:
    """The parameters that settings dataclasses declare with `setting`, in field order;
    their other fields are not parameters."""
    return tuple(
        Parameter(item.name, item.default, *item.metadata[PARAMETER])
        for cls in settings
        for item in fields(cls)
        if PARAMETER in item.metadata
    )


def settings_from(cls: type[T], values: Mapping[str, ParameterValue], **others: Any) -> T:
    """A settings dataclass from parameter values: each `setting` field's value (its default
    when not given), of its default's type; `others` give the fields that are not parameters."""
    chosen = {
        parameter.name: type(parameter.default)(values.get(parameter.name, parameter.default))
        for parameter in parameters_of(cls)
    }
    return cls(**chosen, **others)


def lazy(module: str, name: str) -> Callable[..., Any]:
    """A factory that imports `module` only when it builds `name(**parameters)`, so that
    registering a plugin loads none of its stage's heavy dependencies (e.g. PyBullet)."""

    def build(**parameters: Any) -> Any:
        return getattr(importlib.import_module(module), name)(**parameters)

    return build


@dataclass(frozen=True)
class StageImplementation:
    """A named implementation of one stage, as a plugin registers it."""

    name: str
    factory: Callable[..., Any]
    description: str
    parameters: tuple[Parameter, ...] = ()
    inputs: tuple[str, ...] = ()
    """Extra inputs the stage method takes by keyword, among those its stage offers (the
    stage table's `extra_inputs`, e.g. "markers"); the pipeline passes exactly these."""

    def resolve_parameters(self, given: Mapping[str, ParameterValue]) -> dict[str, Any]:
        """Defaults overridden by `given`; an unknown name raises ValueError listing the valid."""
        known = {parameter.name: parameter for parameter in self.parameters}
        unknown = sorted(set(given) - set(known))
        if unknown:
            valid = ", ".join(known) or "none"
            raise ValueError(f"unknown parameter {unknown} for '{self.name}'; valid: {valid}")
        values = {name: parameter.default for name, parameter in known.items()}
        for name, value in given.items():
            values[name] = known[name].check(value)
        return values

    def create(self, given: Mapping[str, ParameterValue] | None = None) -> Any:
        """Build the stage object with the resolved parameters."""
        return self.factory(**self.resolve_parameters(given or {}))
