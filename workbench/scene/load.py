"""The scene folder: scene.toml, calibration and demonstration recordings, robot.csv.

`load_scene` validates everything before any stage runs: a missing, malformed or
inconsistent file raises one SceneError naming the file, the field and what was expected.
The optional `truth/` folder of synthetic scenes is never read here.
"""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.errors import DataFileError, SceneError
from workbench.geometry import transform_from_rotation_translation
from workbench.io import read_text
from workbench.scene.fields import TomlFields
from workbench.scene.names import is_plain_name
from workbench.scene.recordings import (
    BoardRecording,
    CalibrationRecording,
    Recording,
    VideoOpener,
    check_resolutions,
    read_board_recording,
    read_calibrations,
    read_demonstrations,
)
from workbench.scene.sections import (
    PLAIN_NAME_EXPECTED,
    BoardSpec,
    check_markers_apart,
    read_calibration_board,
    read_calibration_marker,
    read_cell,
    read_hand,
    read_object,
    read_robots,
    robot_reach_m,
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
from workbench.vision.video import open_video_file_or_folder

PLUGINS = "plugins"
"""The table of scene.toml left to third-party plugins: `[plugins.<name>]`, never checked."""


@dataclass(frozen=True)
class Scene:
    """A validated scene folder: every section of scene.toml a stage uses, as spec objects.

    `settings` is the parsed scene.toml, for the fields of a third-party plugin: its own table
    `settings["plugins"][<name>]` (`[plugins.<name>]`, the one place the loader leaves
    unchecked; no default stage reads it). `T_ref_from_demonstration` (4x4) maps points of the
    demonstration bench's frame, in which its cameras are calibrated, into the reference
    robot's frame (identity: the same frame).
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
    board: BoardSpec | None = None
    board_recording: BoardRecording | None = None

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


def _read_settings(file: Path) -> dict[str, Any]:
    """The parsed scene.toml (UTF-8, a byte order mark allowed)."""
    if not file.exists():
        raise SceneError(file, "scene.toml not found: is this a scene folder?")
    try:
        return tomllib.loads(read_text(file))
    except DataFileError as error:
        raise SceneError(file, str(error).removeprefix(f"{file}: ")) from None
    except tomllib.TOMLDecodeError as error:
        raise SceneError(file, f"not valid TOML ({error})") from None


def load_scene(
    root: Path,
    open_video: VideoOpener = open_video_file_or_folder,
    urdf_folders: Sequence[Path] | None = None,
) -> Scene:
    """Read and validate the scene folder `root`; raises SceneError on any problem.

    A robot's URDF is looked up relative to scene.toml, then in each of `urdf_folders`
    (default: `workbench.urdf.urdf_folders()`, pybullet_data's models). Every field of
    scene.toml is checked first (an unknown one is refused too, except in `[plugins]`), then
    the recordings.
    """
    root = Path(root)
    file = root / "scene.toml"
    folders = default_urdf_folders() if urdf_folders is None else tuple(urdf_folders)
    sections = _read_sections(file, _read_settings(file), root, folders)
    reach = {
        name: robot_reach_m(robot, sections["calibration_marker"])
        for name, robot in sections["robots"].items()
    }
    calibrations = read_calibrations(root, reach, sections["camera_names"], open_video)
    demonstrations = read_demonstrations(root, sections["camera_names"], open_video)
    board = None
    if sections["board"] is not None:
        board = read_board_recording(root, sections["camera_names"], open_video)
    boards = [] if board is None else [board]
    check_resolutions([*calibrations.values(), *demonstrations.values(), *boards])
    return Scene(
        root=root.resolve(),
        calibrations=calibrations,
        demonstrations=demonstrations,
        board_recording=board,
        **sections,
    )


def _read_sections(
    file: Path, settings: dict[str, Any], root: Path, folders: tuple[Path, ...]
) -> dict[str, Any]:
    """Every section of scene.toml, as the `Scene` fields they fill; a key that no section
    reads is refused once they are read."""
    fields = TomlFields(file, _scene_error)
    cameras_table = fields.table(settings, "cameras")
    calibration = fields.table(settings, "calibration")
    robots = read_robots(fields, settings, root, folders)
    reference = fields.value(
        calibration,
        "reference_robot",
        "calibration",
        f"one of the robots {sorted(robots)}",
        lambda v: isinstance(v, str) and v in robots,
    )
    sections = dict(
        name=fields.string(settings, "name"),
        camera_names=_read_camera_names(fields, cameras_table),
        fps=fields.number(cameras_table, "fps", "cameras", positive=True),
        reference_robot=reference,
        calibration_marker=read_calibration_marker(fields, calibration, robots),
        object=read_object(fields, settings),
        hand=read_hand(fields, settings),
        robots=robots,
        cell=read_cell(fields, settings, robots),
        T_ref_from_demonstration=_read_demonstration_frame(fields, settings),
        board=read_calibration_board(fields, calibration, root),
        settings=settings,
    )
    check_markers_apart(fields, sections["object"], sections["hand"])
    fields.table(settings, PLUGINS, default={})
    fields.refuse_unknown(settings, free=(PLUGINS,))
    return sections


def _read_camera_names(fields: TomlFields, cameras: dict[str, Any]) -> tuple[str, ...]:
    names = fields.value(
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
    for i, name in enumerate(names):
        if not is_plain_name(name):
            raise fields.fail(
                f"cameras.names[{i}]", f"a camera name that is {PLAIN_NAME_EXPECTED}", name
            )
    return tuple(names)
