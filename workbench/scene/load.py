"""The scene folder: scene.toml, calibration and demonstration recordings, robot.csv.

`load_scene` validates everything before any stage runs: a missing, malformed or
inconsistent file raises one SceneError naming the file, the field and what was expected.
The optional `truth/` folder of synthetic scenes is never read here.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.errors import DataFileError, SceneError
from workbench.geometry import transform_from_rotation_translation
from workbench.io import read_csv
from workbench.scene.fields import TomlFields
from workbench.scene.sections import (
    read_calibration_marker,
    read_cell,
    read_hand,
    read_object,
    read_robots,
)
from workbench.scene.specs import (
    CellSpec,
    HandSpec,
    MarkerSpec,
    ObjectSpec,
    RobotMarkerSpec,
    RobotSpec,
)
from workbench.urdf import urdf_folders as default_urdf_folders
from workbench.vision.video import VideoSource, find_camera_video, open_video_file_or_folder

ROBOT_CSV_HEADER = ("frame", "x", "y", "z")
VideoOpener = Callable[[Path], "VideoSource | None"]


@dataclass(frozen=True)
class Recording:
    """One recording by every camera: the video of each camera and the common frame count."""

    name: str
    folder: Path
    videos: dict[str, VideoSource]
    frame_count: int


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


@dataclass(frozen=True)
class Scene:
    """A validated scene folder: every section of scene.toml a stage uses, as spec objects.

    `settings` is the parsed scene.toml, only for fields a third-party plugin adds (no default
    stage reads it). `T_ref_from_demonstration` (4x4) maps points of the demonstration bench's
    frame, in which its cameras are calibrated, into the reference robot's frame (identity: the
    same frame).
    """

    root: Path
    name: str
    camera_names: tuple[str, ...]
    fps: float
    reference_robot: str
    calibration_marker: RobotMarkerSpec
    object: ObjectSpec
    hand: HandSpec | None
    robots: dict[str, RobotSpec]
    cell: CellSpec | None
    calibrations: dict[str, CalibrationRecording]
    demonstrations: dict[str, Recording]
    settings: dict[str, Any]
    T_ref_from_demonstration: np.ndarray = field(default_factory=lambda: np.eye(4))

    @property
    def demonstrated_at_a_bench(self) -> bool:
        """True when the demonstrations were filmed at a separate bench, whose cameras are
        calibrated in a frame of its own (`T_ref_from_demonstration` is not the identity)."""
        return not np.array_equal(self.T_ref_from_demonstration, np.eye(4))

    @property
    def hand_markers(self) -> tuple[MarkerSpec, ...]:
        """The markers on the demonstrator's hand (none without `[hand]`)."""
        return self.hand.markers if self.hand else ()


def _scene_error(file: Path, field: str, text: str) -> SceneError:
    return SceneError(file, f"expected {text}", field=field)


def _read_demonstration_frame(fields: TomlFields, settings: dict) -> np.ndarray:
    """The optional `[demonstration]` transform q_ref = R q_demo + P (identity when absent)."""
    table = fields.table(settings, "demonstration", default={})
    rpy_deg = fields.vector(table, "rotation_rpy_deg", "demonstration", 3, default=(0.0, 0.0, 0.0))
    translation = fields.vector(table, "translation", "demonstration", 3, default=(0.0, 0.0, 0.0))
    rotation = Rotation.from_euler("xyz", rpy_deg, degrees=True).as_matrix()
    return transform_from_rotation_translation(rotation, translation)


def _open_recording(
    name: str, folder: Path, cameras: tuple[str, ...], open_video: VideoOpener
) -> tuple[dict[str, VideoSource], int]:
    if not folder.is_dir():
        raise SceneError(folder, "recording folder not found")
    videos = {}
    for camera in cameras:
        path = find_camera_video(folder, camera)
        if path is None:
            raise SceneError(
                folder,
                f"no video for camera '{camera}': expected {camera}.mp4 "
                f"(or another video file) or a folder {camera}/ of PNG frames",
            )
        video = open_video(path)
        if video is None:
            raise SceneError(path, "no installed video reader can open this file")
        videos[camera] = video
    counts = {camera: video.frame_count for camera, video in videos.items()}
    if len(set(counts.values())) > 1:
        raise SceneError(folder, f"every camera must have the same frame count, found {counts}")
    return videos, next(iter(counts.values()))


def _read_robot_points(path: Path, frame_count: int) -> RobotPoints:
    try:
        rows = read_csv(path, ROBOT_CSV_HEADER)
    except DataFileError as error:
        raise SceneError(path, str(error).removeprefix(f"{path}: ")) from None
    frames, positions = [], []
    for line, row in enumerate(rows, start=2):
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
        if frames and frame <= frames[-1]:
            raise SceneError(
                path, f"line {line}: frames must increase, found {frame} after {frames[-1]}"
            )
        frames.append(frame)
        positions.append(point)
    if not frames:
        raise SceneError(path, "expected at least one rest frame, found none")
    return RobotPoints(np.array(frames), np.array(positions))


def _read_calibrations(
    root: Path, robots: dict[str, RobotSpec], cameras: tuple[str, ...], open_video: VideoOpener
) -> dict[str, CalibrationRecording]:
    recordings = {}
    for robot in robots:
        folder = root / "calibration" / robot
        videos, count = _open_recording(robot, folder, cameras, open_video)
        points = _read_robot_points(folder / "robot.csv", count)
        recordings[robot] = CalibrationRecording(robot, folder, videos, count, points)
    return recordings


def _read_demonstrations(
    root: Path, cameras: tuple[str, ...], open_video: VideoOpener
) -> dict[str, Recording]:
    folder = root / "demonstrations"
    names = (
        sorted(path.name for path in folder.iterdir() if path.is_dir()) if folder.is_dir() else []
    )
    if not names:
        raise SceneError(folder, "expected at least one demonstration folder, found none")
    return {
        name: Recording(
            name, folder / name, *_open_recording(name, folder / name, cameras, open_video)
        )
        for name in names
    }


def _read_settings(file: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SceneError(file, "scene.toml not found: is this a scene folder?") from None
    except tomllib.TOMLDecodeError as error:
        raise SceneError(file, f"not valid TOML ({error})") from None


def load_scene(
    root: Path,
    open_video: VideoOpener = open_video_file_or_folder,
    urdf_folders: Sequence[Path] | None = None,
) -> Scene:
    """Read and validate the scene folder `root`; raises SceneError on any problem.

    A robot's URDF is looked up relative to scene.toml, then in each of `urdf_folders`
    (default: `workbench.urdf.urdf_folders()`, pybullet_data's models).
    """
    root = Path(root)
    file = root / "scene.toml"
    settings = _read_settings(file)
    fields = TomlFields(file, _scene_error)
    cameras_table = fields.table(settings, "cameras")
    cameras = _read_camera_names(fields, cameras_table)
    calibration = fields.table(settings, "calibration")
    folders = default_urdf_folders() if urdf_folders is None else tuple(urdf_folders)
    robots = read_robots(fields, settings, root, folders)
    reference = fields.value(
        calibration,
        "reference_robot",
        "calibration",
        f"one of the robots {sorted(robots)}",
        lambda v: isinstance(v, str) and v in robots,
    )
    return Scene(
        root=root.resolve(),
        name=fields.string(settings, "name"),
        camera_names=cameras,
        fps=fields.number(cameras_table, "fps", "cameras", positive=True),
        reference_robot=reference,
        calibration_marker=read_calibration_marker(fields, calibration),
        object=read_object(fields, settings),
        hand=read_hand(fields, settings),
        robots=robots,
        cell=read_cell(fields, settings, robots),
        T_ref_from_demonstration=_read_demonstration_frame(fields, settings),
        calibrations=_read_calibrations(root, robots, cameras, open_video),
        demonstrations=_read_demonstrations(root, cameras, open_video),
        settings=settings,
    )


def _read_camera_names(fields: TomlFields, cameras: dict[str, Any]) -> tuple[str, ...]:
    return tuple(
        fields.value(
            cameras,
            "names",
            "cameras",
            "a list of at least 2 distinct camera names",
            lambda v: (
                isinstance(v, list)
                and len(v) >= 2
                and len(set(v)) == len(v)
                and all(isinstance(name, str) and name for name in v)
            ),
        )
    )
