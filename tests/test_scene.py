"""The scene loader: a valid scene loads; every missing or malformed piece is named."""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from scenes import CAMERAS, DEMO_FRAMES, SETTINGS, write_frames, write_scene

from workbench.errors import SceneError
from workbench.framework.cli import main
from workbench.scene import load_scene


def test_valid_scene_loads_with_units_and_recordings(scene_dir: Path) -> None:
    scene = load_scene(scene_dir)
    assert scene.camera_names == CAMERAS
    assert scene.fps == 15.0
    assert [marker.name for marker in scene.object.markers] == ["red", "green", "blue", "yellow"]
    assert scene.object.markers[1].position_m == (0.025, 0.015, 0.0)
    assert scene.hand_markers[0].color_rgb == (250, 140, 30)
    assert scene.robots["left"].urdf.is_file()
    assert scene.cell.robots["left"].base_position_m == (0.0, 0.0, 0.625)
    calibration = scene.calibrations["left"]
    np.testing.assert_array_equal(calibration.robot_points.frames, [1, 3])
    np.testing.assert_array_equal(calibration.robot_points.positions_m[1], [0.5, 0.1, 0.25])
    demo = scene.demonstrations["demo1"]
    assert demo.frame_count == DEMO_FRAMES
    first = next(demo.videos["cam0"].frames())
    assert first.shape == (24, 32, 3) and first.dtype == np.uint8


def _without(path: str) -> Callable[[dict], None]:
    """Delete the setting at a dotted path (list items by index)."""

    def mutate(settings: dict) -> None:
        *parents, last = path.split(".")
        target = settings
        for key in parents:
            target = target[int(key)] if key.isdigit() else target[key]
        del target[int(last) if last.isdigit() else last]

    return mutate


def _setting(path: str, value: object) -> Callable[[dict], None]:
    def mutate(settings: dict) -> None:
        *parents, last = path.split(".")
        target = settings
        for key in parents:
            target = target[int(key)] if key.isdigit() else target[key]
        target[int(last) if last.isdigit() else last] = value

    return mutate


REQUIRED_FIELDS = [
    "name",
    "cameras",
    "cameras.names",
    "cameras.fps",
    "calibration",
    "calibration.reference_robot",
    "calibration.marker",
    "calibration.marker.color",
    "object",
    "object.shape",
    "object.size",
    "object.mass",
    "object.markers",
    "object.markers.0.name",
    "object.markers.0.color",
    "object.markers.0.position",
    "robots",
    "robots.0.name",
    "robots.0.urdf",
    "cell.table",
    "cell.table.height",
    "cell.table.size",
    "cell.robots",
    "cell.robots.left",
    "cell.robots.left.base_position",
    "hand.markers.0.color",
]


def _field_name(path: str) -> str:
    """How the loader names a dotted path: list indices in brackets."""
    parts = path.split(".")
    named = parts[0]
    for part in parts[1:]:
        named += f"[{part}]" if part.isdigit() else f".{part}"
    return named


@pytest.mark.parametrize("path", REQUIRED_FIELDS)
def test_missing_field_is_named(tmp_path: Path, path: str) -> None:
    settings = copy.deepcopy(SETTINGS)
    _without(path)(settings)
    root = write_scene(tmp_path / "scene", settings)
    with pytest.raises(SceneError) as raised:
        load_scene(root)
    assert raised.value.file == root / "scene.toml"
    assert raised.value.field == _field_name(path)
    assert "expected" in str(raised.value) and "found nothing" in str(raised.value)


MALFORMED = [
    ("cameras.fps", -15.0, "cameras.fps", "positive number"),
    ("cameras.fps", "fast", "cameras.fps", "positive number"),
    ("cameras.names", ["cam0"], "cameras.names", "at least 2"),
    ("cameras.names", ["cam0", "cam0"], "cameras.names", "distinct"),
    ("calibration.reference_robot", "right", "calibration.reference_robot", "one of the robots"),
    ("calibration.marker.color", [300, 0, 0], "calibration.marker.color", "3 integers 0-255"),
    ("object.shape", "sphere", "object.shape", "'box'"),
    ("object.size", [0.05, 0.06], "object.size", "3 numbers"),
    ("object.size", [0.05, 0.0, 0.05], "object.size", "positive extents"),
    ("object.mass", 0, "object.mass", "positive number"),
    ("object.markers", SETTINGS["object"]["markers"][:2], "object.markers", "at least 3"),
    ("object.markers.1.name", "red", "object.markers", "unique names"),
    ("object.markers.2.color", [1, 2], "object.markers[2].color", "RGB colour"),
    ("object.markers.3.position", [0, "x", 0], "object.markers[3].position", "3 numbers"),
    ("robots.0.urdf", "no/such.urdf", "robots[0].urdf", "URDF path"),
    ("cell.table.height", -1.0, "cell.table.height", "positive number"),
    ("cell.robots.left.base_position", [0, 0], "cell.robots.left.base_position", "3 numbers"),
    ("hand.markers.0.color", "orange", "hand.markers[0].color", "RGB colour"),
]


@pytest.mark.parametrize(("path", "value", "field", "expected"), MALFORMED)
def test_malformed_field_is_named(
    tmp_path: Path, path: str, value: object, field: str, expected: str
) -> None:
    settings = copy.deepcopy(SETTINGS)
    _setting(path, value)(settings)
    root = write_scene(tmp_path / "scene", settings)
    with pytest.raises(SceneError) as raised:
        load_scene(root)
    assert raised.value.field == field
    assert expected in str(raised.value)


def _replace(relative: str, text: str) -> Callable[[Path], None]:
    def mutate(root: Path) -> None:
        (root / relative).write_text(text, encoding="utf-8")

    return mutate


def _remove(relative: str) -> Callable[[Path], None]:
    def mutate(root: Path) -> None:
        target = root / relative
        if target.is_dir():
            for child in sorted(target.rglob("*"), reverse=True):
                child.unlink() if child.is_file() else child.rmdir()
            target.rmdir()
        else:
            target.unlink()

    return mutate


def _add_frames(relative: str, count: int) -> Callable[[Path], None]:
    def mutate(root: Path) -> None:
        write_frames(root / relative, count)

    return mutate


ROBOT_CSV = "calibration/left/robot.csv"
BROKEN_FILES = [
    ("no scene.toml", _remove("scene.toml"), "scene.toml", "not found"),
    ("TOML syntax", _replace("scene.toml", "name = [unclosed"), "scene.toml", "not valid TOML"),
    ("no calibration", _remove("calibration/left"), "calibration/left", "not found"),
    ("no robot.csv", _remove(ROBOT_CSV), ROBOT_CSV, "file not found"),
    ("robot.csv header", _replace(ROBOT_CSV, "f,x,y\n1,0,0\n"), ROBOT_CSV, "frame,x,y,z"),
    ("robot.csv text", _replace(ROBOT_CSV, "frame,x,y,z\n1,a,0,0\n"), ROBOT_CSV, "line 2"),
    ("robot.csv columns", _replace(ROBOT_CSV, "frame,x,y,z\n1,0,0\n"), ROBOT_CSV, "4 columns"),
    ("robot.csv frame", _replace(ROBOT_CSV, "frame,x,y,z\n9,0,0,0\n"), ROBOT_CSV, "0..3"),
    (
        "robot.csv order",
        _replace(ROBOT_CSV, "frame,x,y,z\n2,0,0,0\n1,0,0,0\n"),
        ROBOT_CSV,
        "must increase",
    ),
    ("robot.csv empty", _replace(ROBOT_CSV, "frame,x,y,z\n"), ROBOT_CSV, "at least one"),
    ("no demonstrations", _remove("demonstrations"), "demonstrations", "at least one"),
    (
        "no camera video",
        _remove("demonstrations/demo1/cam1"),
        "demonstrations/demo1",
        "no video for camera 'cam1'",
    ),
    (
        "frame counts",
        _add_frames("demonstrations/demo1/cam1", DEMO_FRAMES + 2),
        "demonstrations/demo1",
        "same frame count",
    ),
    (
        "frame gap",
        _remove("demonstrations/demo1/cam0/000002.png"),
        "demonstrations/demo1/cam0",
        "without gaps",
    ),
    (
        "bad png",
        _replace("demonstrations/demo1/cam0/000000.png", "not a png"),
        "demonstrations/demo1/cam0/000000.png",
        "not a readable PNG",
    ),
    (
        "bad video",
        lambda root: (
            _remove("demonstrations/demo1/cam0")(root),
            _replace("demonstrations/demo1/cam0.mp4", "garbage")(root),
        ),
        "demonstrations/demo1/cam0.mp4",
        "cannot open",
    ),
]


@pytest.mark.parametrize(
    ("mutate", "file", "expected"),
    [case[1:] for case in BROKEN_FILES],
    ids=[case[0] for case in BROKEN_FILES],
)
def test_broken_file_is_named(scene_dir: Path, mutate, file: str, expected: str) -> None:
    mutate(scene_dir)
    with pytest.raises(SceneError) as raised:
        load_scene(scene_dir)
    assert raised.value.file == scene_dir / file
    assert expected in str(raised.value)


@pytest.mark.parametrize(
    ("mutate", "file", "expected"),
    [case[1:] for case in BROKEN_FILES[:4]],
    ids=[case[0] for case in BROKEN_FILES[:4]],
)
def test_run_on_broken_scene_writes_nothing(
    scene_dir: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    mutate,
    file: str,
    expected: str,
) -> None:
    mutate(scene_dir)
    out = tmp_path / "run"
    assert main(["run", str(scene_dir), "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.startswith("workbench: error: ") and expected in error
    assert "Traceback" not in error
    assert not out.exists()


def test_bad_field_in_cli_run_writes_nothing(tmp_path: Path, capsys) -> None:
    settings = copy.deepcopy(SETTINGS)
    settings["object"]["markers"][0]["color"] = [0, 0]
    root = write_scene(tmp_path / "scene", settings)
    out = tmp_path / "run"
    assert main(["run", str(root), "--out", str(out)]) == 2
    assert "object.markers[0].color" in capsys.readouterr().err
    assert not out.exists()
