"""Segments of a demonstrated object path: rest, constrained and unconstrained motion."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Self

import numpy as np

from workbench.io import write_json
from workbench.model.codec import Record, array_field, decode_file, encode

SEGMENT_KINDS = ("rest", "constrained", "unconstrained")


@dataclass(eq=False)
class Segment(Record):
    """A run of frames `start`..`end` (inclusive) of one kind of motion.

    `plane` is [nx, ny, nz, d] with n.x + d = 0 (unit normal, metres) for constrained motion,
    which slides on that plane; None otherwise. `residual_m` is the RMS distance of the
    run's points from the plane, where there is one.
    """

    kind: str
    start: int
    end: int
    plane: np.ndarray | None = array_field(float, (4,), optional=True)
    residual_m: float | None = None

    def check(self) -> None:
        if self.kind not in SEGMENT_KINDS:
            raise ValueError(f"Segment.kind: expected one of {SEGMENT_KINDS}, found '{self.kind}'")
        if self.start > self.end:
            raise ValueError(f"Segment: start {self.start} is after end {self.end}")


@dataclass(eq=False)
class Segmentation(Record):
    """The segments of one demonstration, in order, and the support planes found."""

    segments: list[Segment]
    support_planes: np.ndarray = array_field(float, (-1, 4))


@dataclass(eq=False)
class Segmentations(Record, Mapping[str, Segmentation]):
    """The segmentation of every demonstration, by demonstration name (segments.json)."""

    demos: dict[str, Segmentation] = field(default_factory=dict)

    def __getitem__(self, demo: str) -> Segmentation:
        return self.demos[demo]

    def __iter__(self) -> Iterator[str]:
        return iter(self.demos)

    def __len__(self) -> int:
        return len(self.demos)

    def save(self, path: Path) -> None:
        """Write segments.json: one Segmentation per demonstration name."""
        write_json(path, encode(self.demos))

    @classmethod
    def load(cls, path: Path) -> Self:
        """Read segments.json written by `save`."""
        return cls(decode_file(dict[str, Segmentation], path))
