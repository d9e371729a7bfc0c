"""Typed records with numpy array fields, and their exact JSON encoding.

A `Record` is a dataclass whose array fields are declared with `array_field(dtype, shape)`:
values are coerced to that dtype and their shapes checked on construction, so a malformed
file fails at the boundary. `encode` turns a record into plain JSON data (arrays as nested
lists, NaN as null); `decode` rebuilds it from the type hints. Python floats print their
shortest exact representation, so a save/load round trip is exact.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, Self

import numpy as np

from workbench.errors import DataFileError
from workbench.io import read_json, write_json


def array_field(dtype: type, shape: tuple[int, ...], *, optional: bool = False) -> Any:
    """Declare an array field of `dtype`; -1 in `shape` is a free axis length."""
    metadata = {"dtype": dtype, "shape": shape, "optional": optional}
    if optional:
        return dataclasses.field(default=None, metadata=metadata)
    return dataclasses.field(metadata=metadata)


def _coerce_array(owner: str, field: dataclasses.Field, value: Any) -> np.ndarray | None:
    meta = field.metadata
    if value is None and meta["optional"]:
        return None
    expected = meta["shape"]
    array = np.asarray(value, dtype=meta["dtype"])
    if array.size == 0 and array.ndim != len(expected):
        array = array.reshape(tuple(max(length, 0) for length in expected))
    fits = array.ndim == len(expected) and all(
        want in (-1, got) for want, got in zip(expected, array.shape, strict=True)
    )
    if not fits:
        wanted = "(" + ", ".join("N" if n == -1 else str(n) for n in expected) + ")"
        raise ValueError(f"{owner}.{field.name}: expected shape {wanted}, found {array.shape}")
    return array


class Record:
    """Base of the data model's dataclasses: array coercion, checks, equality, JSON files."""

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for field in dataclasses.fields(self):  # type: ignore[arg-type]
            if "dtype" in field.metadata:
                setattr(self, field.name, _coerce_array(owner, field, getattr(self, field.name)))
        self.check()

    def check(self) -> None:
        """Raise ValueError when fields disagree with each other (override where needed)."""

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(
            _values_equal(getattr(self, field.name), getattr(other, field.name))
            for field in dataclasses.fields(self)  # type: ignore[arg-type]
        )

    __hash__ = None  # type: ignore[assignment]

    def save(self, path: Path) -> None:
        """Write this record to `path` as JSON, atomically."""
        write_json(path, encode(self))

    @classmethod
    def load(cls, path: Path) -> Self:
        """Read a record of this type from a JSON file written by `save`."""
        return decode_file(cls, path)


def _values_equal(left: Any, right: Any) -> bool:
    if isinstance(left, np.ndarray) or isinstance(right, np.ndarray):
        return (
            isinstance(left, np.ndarray)
            and isinstance(right, np.ndarray)
            and left.dtype == right.dtype
            and np.array_equal(left, right, equal_nan=left.dtype.kind == "f")
        )
    if isinstance(left, float) and isinstance(right, float):
        return left == right or (math.isnan(left) and math.isnan(right))
    if isinstance(left, list | tuple) and isinstance(right, list | tuple):
        return len(left) == len(right) and all(map(_values_equal, left, right))
    if isinstance(left, dict) and isinstance(right, dict):
        return left.keys() == right.keys() and all(_values_equal(left[k], right[k]) for k in left)
    return bool(left == right)


def encode(value: Any) -> Any:
    """Plain JSON data for a record, array, or container of them (NaN becomes null)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            field.name: encode(getattr(value, field.name)) for field in dataclasses.fields(value)
        }
    if isinstance(value, np.ndarray):
        return encode(value.tolist())
    if isinstance(value, np.generic):
        return encode(value.item())
    if isinstance(value, float):
        return None if math.isnan(value) else value
    if isinstance(value, list | tuple):
        return [encode(item) for item in value]
    if isinstance(value, dict):
        return {str(key): encode(item) for key, item in value.items()}
    if isinstance(value, Path):
        return str(value)
    return value


def decode(hint: Any, data: Any) -> Any:
    """Rebuild a value of type `hint` from data made by `encode`."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = [arg for arg in typing.get_args(hint) if arg is not type(None)]
        return None if data is None else decode(options[0], data)
    if origin is list:
        (item_hint,) = typing.get_args(hint)
        return [decode(item_hint, item) for item in data]
    if origin is tuple:
        return tuple(decode(typing.get_args(hint)[0], item) for item in data)
    if origin is dict:
        _, value_hint = typing.get_args(hint)
        return {key: decode(value_hint, item) for key, item in data.items()}
    if dataclasses.is_dataclass(hint):
        return decode_record(hint, data)
    if hint is float:
        return math.nan if data is None else float(data)
    return data


def decode_record(cls: type, data: Any, **known: Any) -> Any:
    """Rebuild a record of type `cls`; fields in `known` are taken as given, not decoded."""
    if not isinstance(data, dict):
        raise ValueError(f"{cls.__name__}: expected an object, found {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    values = dict(known)
    for field in dataclasses.fields(cls):
        if field.name in known:
            continue
        if field.name in data:
            values[field.name] = decode(hints[field.name], data[field.name])
        elif not _has_default(field):
            raise ValueError(f"{cls.__name__}: missing field '{field.name}'")
    return cls(**values)


def _has_default(field: dataclasses.Field) -> bool:
    return (
        field.default is not dataclasses.MISSING or field.default_factory is not dataclasses.MISSING
    )


def decode_file(hint: Any, path: Path) -> Any:
    """Read a JSON file and decode it as `hint`, naming the file in any error."""
    data = read_json(path)
    try:
        return decode(hint, data)
    except (ValueError, TypeError, AttributeError) as error:
        raise DataFileError(f"{path}: {error}") from None
