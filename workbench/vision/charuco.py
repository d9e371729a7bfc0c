"""ChArUco boards: the board file, corner detection in videos, and per-frame timestamps.

A board file (TOML) describes a printed ChArUco board:

```toml
columns = 4                    # squares along the board's x
rows = 5                       # squares along its y
square_size_m = 0.054          # side of one chessboard square, metres
marker_fraction = 0.75         # ArUco marker side / square side
dictionary = "DICT_4X4_1000"   # an OpenCV predefined dictionary (cv2.aruco.DICT_*)
inverted = true                # optional (false): printed white on black
```

`detect_corners` finds the board's inner corners in every frame of a video with
`cv2.aruco.CharucoDetector` (the frame inverted first for an inverted board) and returns
them densely: pixels [frames, corners, 2], NaN where a corner was not found.

Timestamps (`timestamps.csv` beside a recording, as caliscope writes it): header
`sync_index,cam_id,frame_time`, one row per frame of each camera, `frame_time` the capture
time in seconds on a clock shared by the cameras. A camera's rows taken in increasing
`sync_index` are its video's frames 0, 1, 2, ...; other columns are ignored.
`paired_frames` pairs each frame of one camera with the other camera's frame nearest in
time, and `pixels_at_times` interpolates a camera's
corner pixels linearly to the other camera's capture times.
"""

from __future__ import annotations

import csv
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from workbench.errors import DataFileError
from workbench.vision.dlt import CalibrationInputError
from workbench.vision.video import VideoFile, VideoSource

BOARD_FIELDS: dict[str, type] = {
    "columns": int,
    "rows": int,
    "square_size_m": float,
    "marker_fraction": float,
    "dictionary": str,
}
TIMESTAMP_COLUMNS = ("sync_index", "cam_id", "frame_time")


@dataclass(frozen=True)
class Board:
    """A ChArUco board: `columns` x `rows` squares of `square_size_m`, ArUco markers of
    `marker_fraction` of a square from OpenCV's `dictionary`, printed `inverted` or not."""

    columns: int
    rows: int
    square_size_m: float
    marker_fraction: float
    dictionary: str
    inverted: bool = False

    @cached_property
    def opencv_board(self) -> cv2.aruco.CharucoBoard:
        """The board as OpenCV's aruco module describes it."""
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        size = self.square_size_m
        return cv2.aruco.CharucoBoard(
            (self.columns, self.rows), size, size * self.marker_fraction, dictionary
        )

    @property
    def corners_m(self) -> np.ndarray:
        """The inner corners [(columns-1)*(rows-1), 3] in the board's frame (z = 0), metres,
        indexed by OpenCV's ChArUco corner id."""
        return np.asarray(self.opencv_board.getChessboardCorners(), float).reshape(-1, 3)


def _board_value(data: Mapping[str, Any], name: str, kind: type, where: str) -> Any:
    if name not in data:
        raise DataFileError(f"{where}: missing field '{name}' (expected {kind.__name__})")
    value = data[name]
    valid = isinstance(value, kind) or (kind is float and isinstance(value, int))
    if not valid or isinstance(value, bool):
        raise DataFileError(f"{where}, field '{name}': expected {kind.__name__}, found {value!r}")
    return kind(value)


def board_from_mapping(data: Mapping[str, Any], where: str = "board") -> Board:
    """A board from a board file's fields; DataFileError names `where`, the field and what
    was expected."""
    values = {name: _board_value(data, name, kind, where) for name, kind in BOARD_FIELDS.items()}
    inverted = data.get("inverted", False)
    if not isinstance(inverted, bool):
        raise DataFileError(f"{where}, field 'inverted': expected true or false")
    if values["columns"] < 2 or values["rows"] < 2:
        raise DataFileError(f"{where}: expected 2 or more columns and rows of squares")
    if values["square_size_m"] <= 0 or not 0 < values["marker_fraction"] < 1:
        raise DataFileError(
            f"{where}: expected square_size_m > 0 and 0 < marker_fraction < 1, found "
            f"{values['square_size_m']} and {values['marker_fraction']}"
        )
    if not values["dictionary"].startswith("DICT_") or not hasattr(cv2.aruco, values["dictionary"]):
        raise DataFileError(
            f"{where}, field 'dictionary': expected an OpenCV predefined dictionary such as "
            f"DICT_4X4_1000, found {values['dictionary']!r}"
        )
    return Board(**values, inverted=inverted)


def read_board(path: Path) -> Board:
    """The board of a board file (see the module's docstring)."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise DataFileError(f"{path}: cannot read a board TOML file ({error})") from None
    return board_from_mapping(data, str(path))


def corners_in_image(
    board: Board, detector: cv2.aruco.CharucoDetector, image_rgb: np.ndarray
) -> np.ndarray:
    """The board's corner pixels [corners, 2] in one RGB image, NaN where not found."""
    gray = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2GRAY)
    if board.inverted:
        gray = cv2.bitwise_not(gray)
    found, ids, _, _ = detector.detectBoard(gray)
    pixels = np.full((len(board.corners_m), 2), np.nan)
    if ids is not None and len(ids):
        pixels[ids.ravel()] = found.reshape(-1, 2)
    return pixels


def detect_corners(board: Board, video: Path | VideoSource, min_corners: int = 4) -> np.ndarray:
    """Corner pixels [frames, corners, 2] of the board in every frame of a video (a file's
    path, or an opened video) (NaN where not found; a frame with fewer than `min_corners`
    corners is left all NaN). Raises CalibrationInputError when no frame shows the board."""
    detector = cv2.aruco.CharucoDetector(board.opencv_board)
    source = VideoFile.open(Path(video)) if isinstance(video, str | Path) else video
    video = source.path
    pixels = np.stack([corners_in_image(board, detector, frame) for frame in source.frames()])
    few = np.isfinite(pixels[..., 0]).sum(axis=1) < min_corners
    pixels[few] = np.nan
    if few.all():
        raise CalibrationInputError(
            f"{video}: no frame of {len(pixels)} shows {min_corners} or more corners of the "
            f"{board.columns}x{board.rows} {board.dictionary} board"
            + (" (inverted)" if board.inverted else "")
            + "; check the board file (dictionary, size, inverted) and the video"
        )
    return pixels


def _timestamp_rows(path: Path) -> list[dict[str, str]]:
    try:
        with Path(path).open(newline="", encoding="utf-8") as file:
            reader = csv.DictReader(file)
            missing = [name for name in TIMESTAMP_COLUMNS if name not in (reader.fieldnames or [])]
            if missing:
                raise DataFileError(
                    f"{path}: expected a header with columns {', '.join(TIMESTAMP_COLUMNS)}; "
                    f"missing {', '.join(missing)}"
                )
            return list(reader)
    except OSError as error:
        raise DataFileError(f"{path}: cannot read timestamps ({error})") from None


def read_timestamps(path: Path) -> dict[str, np.ndarray]:
    """Capture times (s) of every frame, by camera id: [frames], frame k of a camera being
    its k-th row in increasing sync_index (see the module's docstring)."""
    rows: dict[str, list[tuple[int, float]]] = {}
    for line, row in enumerate(_timestamp_rows(path), start=2):
        try:
            entry = (int(row["sync_index"]), float(row["frame_time"]))
        except (TypeError, ValueError):
            raise DataFileError(
                f"{path}, line {line}: expected an integer sync_index and a frame_time in "
                f"seconds, found {row['sync_index']!r}, {row['frame_time']!r}"
            ) from None
        rows.setdefault(row["cam_id"], []).append(entry)
    if not rows:
        raise DataFileError(f"{path}: no timestamps")
    times = {}
    for camera, entries in rows.items():
        entries.sort()
        order = np.array([sync for sync, _ in entries])
        if np.any(np.diff(order) == 0):
            raise DataFileError(f"{path}: camera {camera} has a sync_index twice")
        times[camera] = np.array([time for _, time in entries])
        if np.any(np.diff(times[camera]) <= 0):
            raise DataFileError(
                f"{path}: camera {camera}'s frame_time does not increase with sync_index"
            )
    return times


def check_frame_times(times_s: np.ndarray, pixels_px: np.ndarray, camera: str) -> None:
    """Refuse timestamps whose count is not the video's frame count."""
    if len(times_s) != len(pixels_px):
        raise DataFileError(
            f"timestamps of camera {camera}: expected one per video frame ({len(pixels_px)}), "
            f"found {len(times_s)}"
        )


def nearest_frames(times_s: np.ndarray, at_s: np.ndarray) -> np.ndarray:
    """The index of the frame nearest in time [N] to each of the times `at_s` [N], for
    increasing frame times `times_s`."""
    if len(times_s) == 1:
        return np.zeros(len(at_s), int)
    after = np.clip(np.searchsorted(times_s, at_s), 1, len(times_s) - 1)
    earlier = np.abs(at_s - times_s[after - 1]) <= np.abs(times_s[after] - at_s)
    return np.where(earlier, after - 1, after)


def paired_frames(times_a_s: np.ndarray, times_b_s: np.ndarray, max_skew_s: float) -> np.ndarray:
    """Pairs [P, 2] of frame indices (a, b): each frame of camera a with camera b's frame
    nearest in time, kept when they are mutual nearest and at most `max_skew_s` apart."""
    nearest_b = nearest_frames(times_b_s, times_a_s)
    nearest_a = nearest_frames(times_a_s, times_b_s)
    frames_a = np.arange(len(times_a_s))
    mutual = nearest_a[nearest_b] == frames_a
    close = np.abs(times_a_s - times_b_s[nearest_b]) <= max_skew_s
    keep = mutual & close
    return np.column_stack([frames_a[keep], nearest_b[keep]])


def pixels_at_times(times_s: np.ndarray, pixels_px: np.ndarray, at_s: np.ndarray) -> np.ndarray:
    """A camera's corner pixels [frames, corners, 2] at the times `at_s` [N]: linear in time
    between the two frames around each time, NaN where either frame lacks a corner or a
    time lies outside the recording."""
    after = np.clip(np.searchsorted(times_s, at_s), 1, len(times_s) - 1)
    before = after - 1
    weight = (at_s - times_s[before]) / (times_s[after] - times_s[before])
    outside = (weight < 0) | (weight > 1)
    weight = weight[:, None, None]
    pixels = (1 - weight) * pixels_px[before] + weight * pixels_px[after]
    pixels[outside] = np.nan
    return pixels
