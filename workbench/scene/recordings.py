"""The recordings of a scene folder: each robot's calibration run (videos and robot.csv), the
optional board recording (`calibration/board/`) and the demonstrations (videos), every one
checked when the scene loads.

Every camera of a recording has the same frame count, at least one frame; every recording of a
camera has that camera's resolution; robot.csv's positions are in metres, within the robot's
reach. A `timestamps.csv` beside a recording gives each camera's capture time of every frame
(docs/scene-format.md#timestamps): one per frame of every camera, increasing.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench.errors import DataFileError, SceneError
from workbench.io import read_csv
from workbench.vision.charuco import read_timestamps
from workbench.vision.video import VIDEO_SUFFIXES, VideoSource, camera_videos

ROBOT_CSV_HEADER = ("frame", "x", "y", "z")
TIMESTAMPS_FILE = "timestamps.csv"
VideoOpener = Callable[[Path], "VideoSource | None"]


@dataclass(frozen=True)
class Recording:
    """One recording by every camera: the video of each camera and the common frame count;
    `frame_times_s`, by camera, the capture time of each frame (s) when `timestamps.csv`
    gives them (None: the cameras are taken as synchronised)."""

    name: str
    folder: Path
    videos: dict[str, VideoSource]
    frame_count: int
    frame_times_s: dict[str, np.ndarray] | None = field(default=None, kw_only=True)


@dataclass(frozen=True)
class RobotPoints:
    """Hand-marker positions a robot reported at its rest frames (its base frame, metres)."""

    frames: np.ndarray
    positions_m: np.ndarray


@dataclass(frozen=True)
class CalibrationRecording(Recording):
    """A robot's calibration run: the videos and the positions the robot reported."""

    robot_points: RobotPoints = field(
        default_factory=lambda: RobotPoints(np.zeros(0), np.zeros((0, 3)))
    )


def _videos_in(folder: Path) -> list[str]:
    """The names of the videos (files or PNG folders) in a recording folder, for messages."""
    return sorted(
        path.name
        for path in folder.iterdir()
        if path.is_dir() or path.suffix.lower() in VIDEO_SUFFIXES
    )


def _open_recording(
    folder: Path, cameras: tuple[str, ...], open_video: VideoOpener
) -> tuple[dict[str, VideoSource], int]:
    if not folder.is_dir():
        raise SceneError(folder, "recording folder not found")
    videos = {}
    for camera in cameras:
        paths = camera_videos(folder, camera)
        if len(paths) > 1:
            names = [path.name for path in paths]
            raise SceneError(folder, f"expected one video for camera '{camera}', found {names}")
        if not paths:
            raise SceneError(
                folder,
                f"no video for camera '{camera}': expected {camera}.mp4 "
                f"(or another video file) or a folder {camera}/ of PNG frames, "
                f"found {_videos_in(folder) or 'no video'} (cameras.names in scene.toml: "
                f"{list(cameras)})",
            )
        video = open_video(paths[0])
        if video is None:
            raise SceneError(paths[0], "no installed video reader can open this file")
        if video.frame_count < 1:
            raise SceneError(paths[0], "expected a video of at least one frame, found none")
        videos[camera] = video
    counts = {camera: video.frame_count for camera, video in videos.items()}
    if len(set(counts.values())) > 1:
        raise SceneError(folder, f"every camera must have the same frame count, found {counts}")
    return videos, next(iter(counts.values()))


def read_frame_times(
    folder: Path, cameras: tuple[str, ...], frame_count: int
) -> dict[str, np.ndarray] | None:
    """The capture times (s) of every camera's frames from `timestamps.csv` in a recording
    folder, by camera (None when there is no such file)."""
    path = folder / TIMESTAMPS_FILE
    if not path.is_file():
        return None
    try:
        times = read_timestamps(path)
    except DataFileError as error:
        raise SceneError(path, str(error).removeprefix(f"{path}").lstrip(":, ")) from None
    if missing := [camera for camera in cameras if camera not in times]:
        raise SceneError(
            path,
            f"expected the times of every camera of scene.toml {list(cameras)} in column "
            f"cam_id, found none for {missing} (found {sorted(times)})",
        )
    for camera in cameras:
        if len(times[camera]) != frame_count:
            raise SceneError(
                path,
                f"expected one time per frame of camera '{camera}' ({frame_count} frames), "
                f"found {len(times[camera])}",
            )
    return {camera: times[camera] for camera in cameras}


def _point(path: Path, line: int, row: list[str], frame_count: int) -> tuple[int, list[float]]:
    try:
        frame, point = int(row[0]), [float(value) for value in row[1:]]
    except ValueError:
        raise SceneError(
            path, f"line {line}: expected an integer frame and 3 numbers, found {row}"
        ) from None
    if not 0 <= frame < frame_count or not np.all(np.isfinite(point)):
        raise SceneError(
            path,
            f"line {line}: expected a frame in 0..{frame_count - 1} "
            f"and finite x, y, z, found {row}",
        )
    return frame, point


def _check_reach(path: Path, line: int, point: list[float], reach_m: float) -> None:
    """Refuse a position beyond the robot's reach, with the hint of millimetres."""
    distance = float(np.linalg.norm(point))
    if distance <= reach_m:
        return
    hint = (
        "; robot.csv is in metres: are these millimetres?"
        if 10 * reach_m < distance <= 1000 * reach_m
        else "; robot.csv is in metres, in the robot's base frame"
    )
    raise SceneError(
        path,
        f"line {line}: expected a marker position within the robot's reach of {reach_m:.2f} m "
        f"from its base, found {point}, {distance:.3g} m away{hint}",
    )


def read_robot_points(path: Path, frame_count: int, reach_m: float) -> RobotPoints:
    """robot.csv: rest frames, strictly increasing, and positions within `reach_m` (m)."""
    try:
        rows = read_csv(path, ROBOT_CSV_HEADER)
    except DataFileError as error:
        raise SceneError(path, str(error).removeprefix(f"{path}: ")) from None
    frames, positions = [], []
    for line, row in enumerate(rows, start=2):
        frame, point = _point(path, line, row, frame_count)
        if frames and frame <= frames[-1]:
            raise SceneError(
                path, f"line {line}: frames must increase, found {frame} after {frames[-1]}"
            )
        _check_reach(path, line, point, reach_m)
        frames.append(frame)
        positions.append(point)
    if not frames:
        raise SceneError(path, "expected at least one rest frame, found none")
    return RobotPoints(np.array(frames), np.array(positions))


def read_calibrations(
    root: Path, reach_m: Mapping[str, float], cameras: tuple[str, ...], open_video: VideoOpener
) -> dict[str, CalibrationRecording]:
    """`calibration/<robot>/` of each robot (by its reach in m): videos and robot.csv."""
    recordings = {}
    for robot, reach in reach_m.items():
        folder = root / "calibration" / robot
        if not folder.is_dir():
            found = _folders(root / "calibration")
            raise SceneError(
                folder,
                f"recording folder not found: expected one folder per robot of scene.toml "
                f"{list(reach_m)} in calibration/, found {found or 'none'}",
            )
        videos, count = _open_recording(folder, cameras, open_video)
        points = read_robot_points(folder / "robot.csv", count, reach)
        times = read_frame_times(folder, cameras, count)
        recordings[robot] = CalibrationRecording(
            robot, folder, videos, count, points, frame_times_s=times
        )
    return recordings


def _folders(folder: Path) -> list[str]:
    """The folders in `folder` but hidden ones (none when it is no folder)."""
    if not folder.is_dir():
        return []
    return sorted(p.name for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))


def read_demonstrations(
    root: Path, cameras: tuple[str, ...], open_video: VideoOpener
) -> dict[str, Recording]:
    """Every folder of `demonstrations/` (hidden ones aside): its videos."""
    folder = root / "demonstrations"
    names = _folders(folder)
    if not names:
        raise SceneError(folder, "expected at least one demonstration folder, found none")
    recordings = {}
    for name in names:
        videos, count = _open_recording(folder / name, cameras, open_video)
        times = read_frame_times(folder / name, cameras, count)
        recordings[name] = Recording(name, folder / name, videos, count, frame_times_s=times)
    return recordings


def check_resolutions(recordings: list[Recording]) -> None:
    """Refuse a camera whose recordings differ in resolution (the calibration holds for one)."""
    first: dict[str, tuple[Path, tuple[int, int]]] = {}
    for recording in recordings:
        for camera, video in recording.videos.items():
            path, size = first.setdefault(camera, (video.path, tuple(video.size_px)))
            if tuple(video.size_px) != size:
                raise SceneError(
                    video.path,
                    f"expected camera '{camera}' at {size[0]}x{size[1]} px as in {path}, "
                    f"found {video.size_px[0]}x{video.size_px[1]} px: every recording of a "
                    "camera must have one resolution",
                )


@dataclass(frozen=True)
class BoardRecording(Recording):
    """`calibration/board/`: a video per camera of the ChArUco board, and the capture times
    (s) of every frame per camera from its `timestamps.csv` (None without one)."""

    times_s: dict[str, np.ndarray] | None = None


def read_board_recording(
    root: Path, cameras: tuple[str, ...], open_video: VideoOpener
) -> BoardRecording:
    """`calibration/board/`, which `[calibration.board]` asks for: a video per camera and the
    optional timestamps.csv, whose `cam_id` is a camera's name or its index in `cameras`."""
    folder = root / "calibration" / "board"
    if not folder.is_dir():
        raise SceneError(
            folder,
            "recording folder not found: [calibration.board] in scene.toml needs a video of "
            f"the board per camera {list(cameras)} in calibration/board/",
        )
    videos, count = _open_recording(folder, cameras, open_video)
    stamps = folder / "timestamps.csv"
    if not stamps.exists():
        return BoardRecording("board", folder, videos, count)
    found = read_timestamps(stamps)
    times = {}
    for index, camera in enumerate(cameras):
        key = camera if camera in found else str(index)
        if key not in found:
            raise SceneError(
                stamps,
                f"no rows for camera '{camera}': expected cam_id '{camera}' or {index} (its "
                f"index in cameras.names), found cam_id {sorted(found)}",
            )
        if len(found[key]) != count:
            raise SceneError(
                stamps,
                f"camera '{camera}' (cam_id {key}): expected {count} rows, one per frame of "
                f"{videos[camera].path.name}, found {len(found[key])}",
            )
        times[camera] = found[key]
    return BoardRecording("board", folder, videos, count, times)
