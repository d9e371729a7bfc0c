"""Pixel tracks: where each marker was seen in each camera, frame by frame."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.errors import DataFileError
from workbench.io import read_npz, write_npz
from workbench.model.codec import Record, array_field


@dataclass(eq=False)
class PixelTracks(Record):
    """Tracks of one recording, indexed [camera, marker, frame].

    Pixels have their origin at the image's top-left corner, u to the right and v down,
    with integer coordinates at pixel centres. `visible` is True where the marker was
    detected; `predicted` is True where the pixel is the filter's prediction instead (the
    marker was occluded or not found); a pixel that is neither is NaN.
    `start_offsets_frames` [C], when the recording's capture times are known
    (`timestamps.csv`), is each camera's start after the first camera's, in frames.
    """

    camera_names: list[str]
    marker_names: list[str]
    fps: float
    pixels_px: np.ndarray = array_field(float, (-1, -1, -1, 2))
    visible: np.ndarray = array_field(bool, (-1, -1, -1))
    predicted: np.ndarray = array_field(bool, (-1, -1, -1))
    start_offsets_frames: np.ndarray | None = array_field(float, (-1,), optional=True)

    def check(self) -> None:
        cameras, markers = len(self.camera_names), len(self.marker_names)
        if self.pixels_px.shape[:2] != (cameras, markers):
            raise ValueError(
                f"PixelTracks.pixels_px: expected {cameras} cameras x {markers} markers, "
                f"found {self.pixels_px.shape[:2]}"
            )
        for name in ("visible", "predicted"):
            if getattr(self, name).shape != self.pixels_px.shape[:3]:
                raise ValueError(f"PixelTracks.{name}: shape differs from pixels_px")
        offsets = self.start_offsets_frames
        if offsets is not None and (offsets.shape != (cameras,) or not np.isfinite(offsets).all()):
            raise ValueError(f"PixelTracks.start_offsets_frames: expected {cameras} finite values")

    @property
    def frame_count(self) -> int:
        """Number of frames of the recording."""
        return self.pixels_px.shape[2]

    def save(self, path: Path) -> None:
        """Write the tracks to an .npz archive."""
        arrays = {
            "camera_names": np.array(self.camera_names, dtype=str),
            "marker_names": np.array(self.marker_names, dtype=str),
            "fps": np.array(self.fps),
            "pixels_px": self.pixels_px,
            "visible": self.visible,
            "predicted": self.predicted,
        }
        if self.start_offsets_frames is not None:
            arrays["start_offsets_frames"] = self.start_offsets_frames
        write_npz(path, arrays)

    @classmethod
    def load(cls, path: Path) -> PixelTracks:
        """Read tracks written by `save`."""
        arrays = read_npz(path)
        try:
            return cls(
                camera_names=arrays["camera_names"].tolist(),
                marker_names=arrays["marker_names"].tolist(),
                fps=float(arrays["fps"]),
                pixels_px=arrays["pixels_px"],
                visible=arrays["visible"],
                predicted=arrays["predicted"],
                start_offsets_frames=arrays.get("start_offsets_frames"),
            )
        except KeyError as error:
            raise DataFileError(f"{path}: missing array {error}") from None
        except ValueError as error:
            raise DataFileError(f"{path}: {error}") from None
