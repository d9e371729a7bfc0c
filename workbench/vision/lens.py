"""OpenCV-style cameras: an intrinsic matrix K, Brown-Conrady distortion and a pose.

A `LensCamera` projects points of a world frame (x_cam = R x_world + t) through K and the
five OpenCV distortion coefficients (k1, k2, p1, p2, k3) to pixels (origin top-left);
`undistorted_rays` removes the distortion from pixels (`cv2.undistortPoints`), and
`points_from_pixels` triangulates points seen by two or more cameras from those rays.

Import and export as plain data: `camera_to_dict` / `camera_from_dict` (fields `size`,
`matrix`, `distortions`, `rotation`, `translation`, as caliscope's camera_array.toml
writes them), and `read_camera_array` / `write_camera_array` for such a TOML file.
`lens_from_calibration` / `calibration_from_lens` convert to and from a `calibration.json`
camera (a DLT and its distortion); `export_intrinsics` / `import_intrinsics` write and read
a calibration's cameras as such a TOML file.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import tomli_w

from workbench.errors import DataFileError
from workbench.model import CameraCalibration
from workbench.vision import dlt
from workbench.vision.dlt import UNDISTORT_CRITERIA

CAMERA_FIELDS = ("size", "matrix", "distortions")
FIELD_SHAPES = {
    "size": (2,),
    "matrix": (3, 3),
    "distortions": (5,),
    "rotation": (3, 3),
    "translation": (3,),
}


@dataclass
class LensCamera:
    """One camera: `matrix` K [3, 3] (px), `distortions` (k1, k2, p1, p2, k3), the image
    `size_px` (width, height), and the pose `rotation` [3, 3], `translation_m` [3] taking
    world points into the camera frame (x_cam = R x + t)."""

    matrix: np.ndarray
    distortions: np.ndarray
    size_px: tuple[int, int]
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    translation_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def pixels_from_points(self, points_m: np.ndarray) -> np.ndarray:
        """Pixels [N, 2] of world points [N, 3] (distortion applied)."""
        rvec, _ = cv2.Rodrigues(self.rotation)
        pixels, _ = cv2.projectPoints(
            np.asarray(points_m, float).reshape(-1, 1, 3),
            rvec,
            np.asarray(self.translation_m, float),
            self.matrix,
            self.distortions,
        )
        return pixels.reshape(-1, 2)

    def undistorted_rays(self, pixels_px: np.ndarray) -> np.ndarray:
        """Normalised image coordinates [N, 2] (z = 1 in the camera frame) of pixels [N, 2],
        the lens distortion removed, iterated to convergence (OpenCV's default of 5 fixed
        iterations leaves errors of pixels towards the corners of a strongly distorted image)."""
        rays = cv2.undistortPoints(
            np.asarray(pixels_px, float).reshape(-1, 1, 2),
            self.matrix,
            self.distortions,
            criteria=UNDISTORT_CRITERIA,
        )
        return rays.reshape(-1, 2)


def points_from_pixels(
    cameras: Sequence[LensCamera], pixels_px: Sequence[np.ndarray]
) -> np.ndarray:
    """World points [N, 3] from their pixels [N, 2] in each camera (NaN where a camera did
    not see a point): the linear least-squares intersection of the undistorted rays.
    Points seen by fewer than two cameras come out NaN."""
    count = len(pixels_px[0])
    rows = np.zeros((count, 2 * len(cameras), 4))
    seen = np.zeros((count, len(cameras)), bool)
    for index, (camera, pixels) in enumerate(zip(cameras, pixels_px, strict=True)):
        seen[:, index] = np.all(np.isfinite(pixels), axis=-1)
        rays = np.full((count, 2), np.nan)
        if seen[:, index].any():
            rays[seen[:, index]] = camera.undistorted_rays(pixels[seen[:, index]])
        projection = np.hstack([camera.rotation, np.reshape(camera.translation_m, (3, 1))])
        for axis in range(2):
            row = rays[:, axis, None] * projection[2] - projection[axis]
            rows[:, 2 * index + axis] = np.where(seen[:, index, None], row, 0.0)
    points = np.full((count, 3), np.nan)
    solvable = seen.sum(axis=1) >= 2
    if solvable.any():
        _, _, vt = np.linalg.svd(rows[solvable])
        homogeneous = vt[:, -1]
        points[solvable] = homogeneous[:, :3] / homogeneous[:, 3:]
    return points


def camera_to_dict(camera: LensCamera) -> dict[str, Any]:
    """Plain data of a camera (lists of floats), the fields caliscope's camera_array.toml
    uses: size, matrix, distortions, rotation, translation."""
    return {
        "size": [int(value) for value in camera.size_px],
        "matrix": np.asarray(camera.matrix, float).tolist(),
        "distortions": np.asarray(camera.distortions, float).tolist(),
        "rotation": np.asarray(camera.rotation, float).tolist(),
        "translation": np.asarray(camera.translation_m, float).tolist(),
    }


def _field(data: Mapping[str, Any], name: str, where: str) -> np.ndarray:
    try:
        value = np.asarray(data[name], float)
    except KeyError:
        raise DataFileError(f"{where}: missing field '{name}'") from None
    except (TypeError, ValueError):
        raise DataFileError(f"{where}, field '{name}': expected numbers") from None
    if value.shape != FIELD_SHAPES[name] or not np.all(np.isfinite(value)):
        raise DataFileError(
            f"{where}, field '{name}': expected finite numbers of shape "
            f"{FIELD_SHAPES[name]}, found shape {value.shape}"
        )
    return value


def camera_from_dict(data: Mapping[str, Any], where: str = "camera") -> LensCamera:
    """A camera from plain data (`camera_to_dict`'s fields; rotation and translation are
    optional, the identity pose by default); DataFileError names `where` and the field."""
    values = {name: _field(data, name, where) for name in CAMERA_FIELDS}
    camera = LensCamera(
        values["matrix"], values["distortions"], tuple(int(v) for v in values["size"])
    )
    if "rotation" in data or "translation" in data:
        camera.rotation = _field(data, "rotation", where)
        camera.translation_m = _field(data, "translation", where)
    return camera


def read_camera_array(path: Path) -> dict[str, LensCamera]:
    """The cameras of a caliscope-style camera_array.toml ([cameras.<id>] tables), by id."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise DataFileError(f"{path}: cannot read a camera array TOML file ({error})") from None
    tables = data.get("cameras")
    if not isinstance(tables, dict) or not tables:
        raise DataFileError(f"{path}: expected [cameras.<id>] tables, found none")
    return {
        str(name): camera_from_dict(table, f"{path}, [cameras.{name}]")
        for name, table in tables.items()
    }


def write_camera_array(path: Path, cameras: Mapping[str, LensCamera]) -> None:
    """Write cameras as a camera_array.toml that `read_camera_array` (and caliscope) read."""
    tables = {name: camera_to_dict(camera) for name, camera in cameras.items()}
    Path(path).write_text(tomli_w.dumps({"cameras": tables}), encoding="utf-8")


def lens_from_calibration(camera: CameraCalibration, size_px: tuple[int, int]) -> LensCamera:
    """The OpenCV-style camera of a DLT camera: K, R, t by `dlt.intrinsics_from_dlt` and its
    distortion. OpenCV's K has no skew: a DLT's (small) skew is dropped."""
    matrix, rotation, translation = dlt.intrinsics_from_dlt(camera.dlt)
    matrix[0, 1] = 0.0
    return LensCamera(matrix, camera.lens.copy(), size_px, rotation, translation)


def calibration_from_lens(camera: LensCamera) -> CameraCalibration:
    """The DLT camera (11 coefficients on undistorted pixels, and the distortion) of an
    OpenCV-style camera, its world frame the DLT's."""
    coefficients = dlt.dlt_from_intrinsics(camera.matrix, camera.rotation, camera.translation_m)
    return CameraCalibration(coefficients, distortion=np.asarray(camera.distortions, float))


def export_intrinsics(
    path: Path, cameras: Mapping[str, CameraCalibration], sizes_px: Mapping[str, tuple[int, int]]
) -> None:
    """Write a calibration's cameras as OpenCV-style K, 5 coefficients and pose per camera
    (a camera_array.toml)."""
    write_camera_array(
        path,
        {name: lens_from_calibration(camera, sizes_px[name]) for name, camera in cameras.items()},
    )


def import_intrinsics(path: Path) -> dict[str, CameraCalibration]:
    """The DLT cameras of a camera_array.toml whose poses are in the calibration's frame."""
    return {name: calibration_from_lens(camera) for name, camera in read_camera_array(path).items()}
