"""The world the executor simulates: where the object truly starts, and how that is known."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.model.codec import Record, array_field
from workbench.model.paths import PosePath

WORLD_SOURCES = ("truth", "reconstruction")


@dataclass(eq=False)
class World(Record):
    """The object's start pose in the reference robot's frame (metres, quaternion x, y, z, w).

    `source` is "truth" when it comes from the scene's truth/<demo>/poses.csv (a synthetic
    scene), "reconstruction" when from the run's poses.csv: the first valid pose of either.
    """

    source: str
    start_position_m: np.ndarray = array_field(float, (3,))
    start_quaternion_xyzw: np.ndarray = array_field(float, (4,))

    def check(self) -> None:
        if self.source not in WORLD_SOURCES:
            raise ValueError(
                f"World.source: expected one of {WORLD_SOURCES}, found {self.source!r}"
            )

    @classmethod
    def starting_at(cls, poses: PosePath, source: str) -> World:
        """The world whose object starts at the first valid pose of `poses`."""
        first = int(np.flatnonzero(poses.valid)[0])
        return cls(source, poses.positions_m[first], poses.quaternions_xyzw[first])
