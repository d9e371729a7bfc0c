"""Atomic file writing and the small readers every stage shares.

Every file is written under a temporary name beside its target and then renamed, so an
interrupted run never leaves a half-written file that looks whole.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import DataFileError

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` when the block succeeds."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(handle)
    temporary_path = Path(temporary)
    temporary_path.chmod(0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual file mode
    try:
        yield temporary_path
        os.replace(temporary_path, path)
    finally:
        temporary_path.unlink(missing_ok=True)


def write_text(path: Path, text: str) -> None:
    """Write `text` to `path` atomically (UTF-8)."""
    with atomic_path(path) as temporary:
        temporary.write_text(text, encoding="utf-8")


def write_json(path: Path, data: Any) -> None:
    """Write `data` as indented, strict JSON (no NaN) atomically."""
    write_text(path, json.dumps(data, indent=2, allow_nan=False) + "\n")


def read_json(path: Path) -> Any:
    """Read a JSON file, naming the file in the error when it is missing or malformed."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataFileError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise DataFileError(f"{path}: is a folder; expected a JSON file") from None
    except UnicodeDecodeError as error:
        raise DataFileError(f"{path}: not UTF-8 text (byte {error.start})") from None
    except json.JSONDecodeError as error:
        raise DataFileError(f"{path}: not valid JSON ({error})") from None
    except OSError as error:
        raise DataFileError(f"{path}: cannot be read ({error.strerror})") from None


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write named arrays to a compressed .npz atomically."""
    with atomic_path(path) as temporary, temporary.open("wb") as stream:
        np.savez_compressed(stream, **arrays)


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """Read every array of an .npz file into memory."""
    try:
        with np.load(path, allow_pickle=False) as archive:
            return {key: archive[key] for key in archive.files}
    except FileNotFoundError:
        raise DataFileError(f"{path}: file not found") from None
    except (ValueError, OSError) as error:
        raise DataFileError(f"{path}: not a readable .npz archive ({error})") from None


def write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    """Write a CSV with a header row atomically; floats keep every digit (exact round trip)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    write_text(path, buffer.getvalue())


def read_csv(path: Path, header: Sequence[str]) -> list[list[str]]:
    """Read a CSV whose first row must be exactly `header`; returns the data rows as strings."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataFileError(f"{path}: file not found") from None
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or [name.strip() for name in rows[0]] != list(header):
        found = ",".join(rows[0]) if rows else "an empty file"
        raise DataFileError(f"{path}: expected the header '{','.join(header)}', found '{found}'")
    body = [row for row in rows[1:] if row]
    for line_number, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise DataFileError(
                f"{path}, line {line_number}: expected {len(header)} columns, found {len(row)}"
            )
    return body
