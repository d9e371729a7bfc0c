"""The scene folder: scene.toml, calibration and demonstration recordings, robot.csv.

`load_scene` validates everything before any stage runs: a missing, malformed or
inconsistent file raises one SceneError naming the file, the field and what was expected.
The optional `truth/` folder of synthetic scenes is never read here.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pybullet_data
from scipy.spatial.transform import Rotation

from workbench.errors import DataFileError, SceneError
from workbench.geometry import transform_from_rotation_translation
from workbench.model.io import read_csv
from workbench.scene.fields import TomlFields
from workbench.vision.video import VideoSource, find_camera_video, open_video_file_or_folder

ROBOT_CSV_HEADER = ("frame", "x", "y", "z")
VideoOpener = Callable[[Path], "VideoSource | None"]


@dataclass(frozen=True)
class MarkerSpec:
    """A coloured marker; `position_m` is in the object frame (None for hand markers)."""

    name: str
    color_rgb: tuple[int, int, int]
    position_m: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class ObjectSpec:
    """The demonstrated object: a box of `size_m` extents centred on its frame's origin."""

    shape: str
    size_m: tuple[float, float, float]
    mass_kg: float
    markers: tuple[MarkerSpec, ...]


@dataclass(frozen=True)
class RobotSpec:
    """A robot of the cell; `urdf` is an absolute path."""

    name: str
    urdf: Path


@dataclass(frozen=True)
class RobotPlacement:
    """Where the simulated cell puts a robot (world frame), and its joint zero offsets."""

    base_position_m: tuple[float, float, float]
    base_rpy_deg: tuple[float, float, float]
    joint_offsets_deg: tuple[float, ...]


@dataclass(frozen=True)
class CellSpec:
    """The simulated world: only the executor reads it, never perception or planning."""

    table_height_m: float
    table_size_m: tuple[float, float]
    robots: dict[str, RobotPlacement]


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
    """A validated scene folder. `settings` is the parsed scene.toml, for added fields.

    `T_ref_from_demonstration` (4x4) maps points of the demonstration bench's frame, in which
    its cameras are calibrated, into the reference robot's frame (identity: the same frame).
    """

    root: Path
    name: str
    camera_names: tuple[str, ...]
    fps: float
    reference_robot: str
    calibration_marker: MarkerSpec
    object: ObjectSpec
    hand_markers: tuple[MarkerSpec, ...]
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


def _scene_error(file: Path, field: str, text: str) -> SceneError:
    return SceneError(file, f"expected {text}", field=field)


def _unique_names(fields: TomlFields, items: list[dict], path: str) -> list[str]:
    names = [fields.string(item, "name", f"{path}[{i}]") for i, item in enumerate(items)]
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise fields.fail(f"{path}", "unique names", f"{repeated} more than once")
    return names


def _read_markers(
    fields: TomlFields, items: list[dict], path: str, with_position: bool
) -> tuple[MarkerSpec, ...]:
    names = _unique_names(fields, items, path)
    return tuple(
        MarkerSpec(
            name=name,
            color_rgb=fields.color(item, "color", f"{path}[{i}]"),
            position_m=fields.vector(item, "position", f"{path}[{i}]", 3)
            if with_position
            else None,
        )
        for i, (name, item) in enumerate(zip(names, items, strict=True))
    )


def _read_object(fields: TomlFields, settings: dict) -> ObjectSpec:
    table = fields.table(settings, "object")
    shape = fields.string(table, "shape", "object", choices=("box",))
    size = fields.vector(table, "size", "object", 3)
    if min(size) <= 0:
        raise fields.fail("object.size", "3 positive extents in metres", list(size))
    markers = _read_markers(
        fields, fields.tables(table, "markers", "object", 3), "object.markers", with_position=True
    )
    return ObjectSpec(shape, size, fields.number(table, "mass", "object", positive=True), markers)


def _resolve_urdf(fields: TomlFields, scene_root: Path, urdf: str, path: str) -> Path:
    for candidate in (scene_root / urdf, Path(pybullet_data.getDataPath()) / urdf):
        if candidate.is_file():
            return candidate.resolve()
    raise fields.fail(path, "a URDF path relative to scene.toml or inside pybullet_data", urdf)


def _read_robots(fields: TomlFields, settings: dict, root: Path) -> dict[str, RobotSpec]:
    items = fields.tables(settings, "robots", "", 1)
    names = _unique_names(fields, items, "robots")
    return {
        name: RobotSpec(
            name,
            _resolve_urdf(
                fields, root, fields.string(item, "urdf", f"robots[{i}]"), f"robots[{i}].urdf"
            ),
        )
        for i, (name, item) in enumerate(zip(names, items, strict=True))
    }


def _read_cell(fields: TomlFields, settings: dict, robots: dict[str, RobotSpec]) -> CellSpec | None:
    table = fields.table(settings, "cell", default=None)
    if table is None:
        return None
    table_spec = fields.table(table, "table", "cell")
    placements = fields.table(table, "robots", "cell")
    return CellSpec(
        table_height_m=fields.number(table_spec, "height", "cell.table", positive=True),
        table_size_m=fields.vector(table_spec, "size", "cell.table", 2),
        robots={name: _read_placement(fields, placements, name) for name in robots},
    )


def _read_placement(fields: TomlFields, placements: dict, name: str) -> RobotPlacement:
    table = fields.table(placements, name, "cell.robots")
    path = f"cell.robots.{name}"
    return RobotPlacement(
        base_position_m=fields.vector(table, "base_position", path, 3),
        base_rpy_deg=fields.vector(table, "base_rpy", path, 3, default=(0.0, 0.0, 0.0)),
        joint_offsets_deg=fields.vector(table, "joint_offsets", path, None, default=()),
    )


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


def load_scene(root: Path, open_video: VideoOpener = open_video_file_or_folder) -> Scene:
    """Read and validate the scene folder `root`; raises SceneError on any problem."""
    root = Path(root)
    file = root / "scene.toml"
    settings = _read_settings(file)
    fields = TomlFields(file, _scene_error)
    cameras_table = fields.table(settings, "cameras")
    cameras = tuple(
        fields.value(
            cameras_table,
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
    calibration = fields.table(settings, "calibration")
    robots = _read_robots(fields, settings, root)
    reference = fields.value(
        calibration,
        "reference_robot",
        "calibration",
        f"one of the robots {sorted(robots)}",
        lambda v: isinstance(v, str) and v in robots,
    )
    marker = fields.table(calibration, "marker", "calibration")
    hand = fields.table(settings, "hand", default={})
    return Scene(
        root=root.resolve(),
        name=fields.string(settings, "name"),
        camera_names=cameras,
        fps=fields.number(cameras_table, "fps", "cameras", positive=True),
        reference_robot=reference,
        calibration_marker=MarkerSpec(
            "calibration", fields.color(marker, "color", "calibration.marker")
        ),
        object=_read_object(fields, settings),
        hand_markers=_read_markers(
            fields,
            fields.tables(hand, "markers", "hand", 1, default=[]),
            "hand.markers",
            with_position=False,
        ),
        robots=robots,
        cell=_read_cell(fields, settings, robots),
        T_ref_from_demonstration=_read_demonstration_frame(fields, settings),
        calibrations=_read_calibrations(root, robots, cameras, open_video),
        demonstrations=_read_demonstrations(root, cameras, open_video),
        settings=settings,
    )
