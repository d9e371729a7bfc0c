"""Reconstructed 3D paths: marker positions and object poses per frame (metres, seconds)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.errors import DataFileError
from workbench.geometry import (
    bridged_rotations,
    bridged_values,
    matrix_from_pose,
    transform_points,
)
from workbench.io import read_csv, write_csv
from workbench.model.codec import Record, array_field

MARKERS_HEADER = ("frame", "marker", "x", "y", "z", "residual_px", "valid", "sigma_m", "estimated")
POSES_HEADER = ("frame", "t", "x", "y", "z", "qx", "qy", "qz", "qw", "valid")


def _parse_rows(path: Path, rows: list[list[str]], parsers: list) -> list[list]:
    parsed = []
    for line_number, row in enumerate(rows, start=2):
        try:
            parsed.append([parse(cell) for parse, cell in zip(parsers, row, strict=True)])
        except ValueError as error:
            raise DataFileError(f"{path}, line {line_number}: {error}") from None
    return parsed


def _parse_flag(cell: str) -> bool:
    if cell not in ("0", "1"):
        raise ValueError(f"expected a flag 0 or 1, found '{cell}'")
    return cell == "1"


@dataclass(eq=False)
class MarkerPath(Record):
    """3D marker positions of one recording, indexed [frame, marker], reference robot frame.

    `valid` is True where the point was triangulated from two or more cameras; then
    `residual_px` is its RMS reprojection residual over those cameras and `sigma_m` its
    standard deviation (square root of the covariance's trace) propagated from pixel noise.
    `estimated` is True where the marker was not triangulated but placed by the object's pose.
    Positions are NaN where neither holds.
    """

    marker_names: list[str]
    frames: np.ndarray = array_field(int, (-1,))
    positions_m: np.ndarray = array_field(float, (-1, -1, 3))
    residual_px: np.ndarray = array_field(float, (-1, -1))
    valid: np.ndarray = array_field(bool, (-1, -1))
    sigma_m: np.ndarray = array_field(float, (-1, -1))
    estimated: np.ndarray = array_field(bool, (-1, -1))

    def check(self) -> None:
        expected = (len(self.frames), len(self.marker_names))
        for name in ("positions_m", "residual_px", "valid", "sigma_m", "estimated"):
            if getattr(self, name).shape[:2] != expected:
                raise ValueError(f"MarkerPath.{name}: expected {expected} frames x markers")

    def transformed(self, transform: np.ndarray) -> MarkerPath:
        """This path in another frame: `transform` (4x4) maps points of this path's frame into
        it. Triangulated and estimated positions move; NaN positions, residuals, flags and
        `sigma_m` (a covariance's trace, unchanged by a rotation) stay as they are."""
        placed = np.all(np.isfinite(self.positions_m), axis=-1)
        positions = self.positions_m.copy()
        positions[placed] = transform_points(np.asarray(transform, float), positions[placed])
        return dataclasses.replace(self, positions_m=positions)

    def save(self, path: Path) -> None:
        """Write markers.csv: one row per frame and marker."""
        rows = [
            [
                int(frame),
                name,
                *self.positions_m[i, j].tolist(),
                float(self.residual_px[i, j]),
                int(self.valid[i, j]),
                float(self.sigma_m[i, j]),
                int(self.estimated[i, j]),
            ]
            for i, frame in enumerate(self.frames)
            for j, name in enumerate(self.marker_names)
        ]
        write_csv(path, MARKERS_HEADER, rows)

    @classmethod
    def load(cls, path: Path) -> MarkerPath:
        """Read markers.csv written by `save`; every frame must list every marker once."""
        parsers = [int, str, float, float, float, float, _parse_flag, float, _parse_flag]
        rows = _parse_rows(path, read_csv(path, MARKERS_HEADER), parsers)
        names = list(dict.fromkeys(row[1] for row in rows))
        frames = sorted({row[0] for row in rows})
        if len(rows) != len(frames) * len(names):
            raise DataFileError(f"{path}: every frame must list each of {names} exactly once")
        row_of = {(row[0], row[1]): row for row in rows}
        try:
            table = [[row_of[(frame, name)] for name in names] for frame in frames]
        except KeyError as missing:
            raise DataFileError(f"{path}: no row for frame and marker {missing}") from None
        return cls(
            marker_names=names,
            frames=np.array(frames),
            positions_m=[[row[2:5] for row in line] for line in table],
            residual_px=[[row[5] for row in line] for line in table],
            valid=[[row[6] for row in line] for line in table],
            sigma_m=[[row[7] for row in line] for line in table],
            estimated=[[row[8] for row in line] for line in table],
        )


@dataclass(eq=False)
class PosePath(Record):
    """Object poses of one recording in the reference robot's frame.

    Quaternions are (x, y, z, w), rotating object-frame vectors into the reference frame;
    `valid` is False for frames whose pose could not be found (values NaN).

    `filled()` is the one gap filler every stage uses (segmenter, bundle, planner, hand): each
    gap between valid poses is bridged by the minimum-jerk path between the poses and
    velocities at its ends (positions per axis, orientations as rotation vectors relative to the
    gap's first pose, `workbench.geometry.bridged_values`), and the frames before the first and
    after the last valid pose hold it. See docs/segmentation.md.
    """

    frames: np.ndarray = array_field(int, (-1,))
    times_s: np.ndarray = array_field(float, (-1,))
    positions_m: np.ndarray = array_field(float, (-1, 3))
    quaternions_xyzw: np.ndarray = array_field(float, (-1, 4))
    valid: np.ndarray = array_field(bool, (-1,))

    def check(self) -> None:
        for name in ("times_s", "positions_m", "quaternions_xyzw", "valid"):
            if len(getattr(self, name)) != len(self.frames):
                raise ValueError(f"PosePath.{name}: expected {len(self.frames)} frames")

    def filled(self, kept: np.ndarray | None = None) -> PosePath:
        """This path with a pose in every frame (all `valid`), from the poses of the `kept`
        frames (default: the valid ones; frames with a non-finite value never count): gaps
        bridged by the minimum-jerk path, the ends holding the nearest kept pose. Raises
        ValueError when no frame has a pose to keep."""
        kept = self.valid if kept is None else np.asarray(kept, bool)
        kept = kept & np.all(np.isfinite(self.positions_m), axis=1)
        kept &= np.all(np.isfinite(self.quaternions_xyzw), axis=1)
        if not kept.any():
            raise ValueError("PosePath: no valid pose to fill the path from")
        return dataclasses.replace(
            self,
            positions_m=bridged_values(self.positions_m, kept),
            quaternions_xyzw=bridged_rotations(self.quaternions_xyzw, kept),
            valid=np.ones(len(self.frames), bool),
        )

    def matrices(self) -> np.ndarray:
        """T_ref_from_object [F, 4, 4] of every frame (NaN where a frame has no pose)."""
        return matrix_from_pose(self.positions_m, self.quaternions_xyzw)

    def transformed(self, transform: np.ndarray) -> PosePath:
        """This path in another frame: `transform` (4x4, rotation R and translation P) maps
        points of this path's frame into it, so each valid pose becomes (R p + P, R R_pose);
        invalid frames stay as they are."""
        transform = np.asarray(transform, float)
        positions, quaternions = self.positions_m.copy(), self.quaternions_xyzw.copy()
        positions[self.valid] = transform_points(transform, positions[self.valid])
        rotation = Rotation.from_matrix(transform[:3, :3])
        quaternions[self.valid] = (rotation * Rotation.from_quat(quaternions[self.valid])).as_quat()
        return dataclasses.replace(self, positions_m=positions, quaternions_xyzw=quaternions)

    def save(self, path: Path) -> None:
        """Write poses.csv: one row per frame."""
        rows = [
            [
                int(frame),
                float(self.times_s[i]),
                *self.positions_m[i].tolist(),
                *self.quaternions_xyzw[i].tolist(),
                int(self.valid[i]),
            ]
            for i, frame in enumerate(self.frames)
        ]
        write_csv(path, POSES_HEADER, rows)

    @classmethod
    def load(cls, path: Path) -> PosePath:
        """Read poses.csv written by `save`."""
        parsers = [int] + [float] * 8 + [_parse_flag]
        rows = _parse_rows(path, read_csv(path, POSES_HEADER), parsers)
        return cls(
            frames=[row[0] for row in rows],
            times_s=[row[1] for row in rows],
            positions_m=np.reshape([row[2:5] for row in rows], (-1, 3)),
            quaternions_xyzw=np.reshape([row[5:9] for row in rows], (-1, 4)),
            valid=[row[9] for row in rows],
        )
