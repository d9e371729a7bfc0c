"""The scene loader: a valid scene loads; every missing or malformed piece is named."""

from __future__ import annotations

import ast
import copy
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from paths_synthetic import carry_demonstration
from scenes import CAMERAS, DEMO_FRAMES, SETTINGS, write_frames, write_scene

from workbench.errors import DataFileError, SceneError
from workbench.framework.cli import main
from workbench.framework.plugins import PluginManager
from workbench.io import read_csv, read_json
from workbench.model import Calibration, RobotCalibration
from workbench.scene import (
    HandGeometry,
    RobotMarkerSpec,
    RobotSpec,
    load_scene,
    run_folder_name,
)
from workbench.scene.sections import robot_reach_m
from workbench.scene.specs import PANDA_GRIPPER
from workbench.simulation import RecipeError, load_recipe
from workbench.urdf import read_urdf, urdf_folders

SAMPLE_DATA = Path(__file__).parents[1] / "sample_data"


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
    """Set the setting at a dotted path, adding the tables on the way that are missing."""

    def mutate(settings: dict) -> None:
        *parents, last = path.split(".")
        target = settings
        for key in parents:
            target = target[int(key)] if key.isdigit() else target.setdefault(key, {})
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
    ("hand.markers", "wrist", "hand.markers", "an array of at least 1 tables"),
    ("hand.geometry", {"palm": 1.0}, "hand.geometry", "only fields among"),
    ("hand.geometry", 0.02, "hand.geometry", "a table"),
    ("hand.geometry.tip_marker_up", "high", "hand.geometry.tip_marker_up", "a number"),
    ("hand.geometry.wrist_marker", [-0.1], "hand.geometry.wrist_marker", "2 numbers"),
    ("hand.geometry.finger_radius", 0, "hand.geometry.finger_radius", "positive number"),
    ("calibration.marker.radius", -0.01, "calibration.marker.radius", "positive number"),
    ("calibration.marker.offset", [0, 0], "calibration.marker.offset", "3 numbers"),
    ("object.color", "brown", "object.color", "RGB colour"),
    ("object.marker_radius", 0, "object.marker_radius", "positive number"),
    ("cell", [], "cell", "a table"),
    ("cell.table", 0.625, "cell.table", "a table"),
    ("cell.table.height", "high", "cell.table.height", "positive number"),
    ("cell.table.size", 1.5, "cell.table.size", "2 numbers"),
    ("cell.table.size", [1.5, 0], "cell.table.size", "positive extents"),
    ("cell.table.center", [0.5], "cell.table.center", "2 numbers"),
    ("cell.robots", [], "cell.robots", "a table"),
    ("cell.robots.left", [0, 0, 0.625], "cell.robots.left", "a table"),
    ("cell.robots.left.base_rpy", "flat", "cell.robots.left.base_rpy", "3 numbers"),
    ("cell.robots.left.base_rpy", [0, 0], "cell.robots.left.base_rpy", "3 numbers"),
    ("cell.robots.left.joint_offsets", [0.1] * 6, "cell.robots.left.joint_offsets", "7 angles"),
    ("cell.robots.left.joint_offsets", [0, "x"], "cell.robots.left.joint_offsets", "numbers"),
    ("cell.robots.left.home", [0.0] * 8, "cell.robots.left.home", "one per arm joint"),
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
    assert raised.value.file == root / "scene.toml"
    assert raised.value.field == field
    assert expected in str(raised.value)


def test_optional_fields_get_their_documented_defaults(tmp_path: Path) -> None:
    settings = copy.deepcopy(SETTINGS)
    del settings["cell"]["robots"]["left"]["base_rpy"]
    scene = load_scene(write_scene(tmp_path / "scene", settings))
    placement = scene.cell.robots["left"]
    assert placement.base_rpy_deg == (0.0, 0.0, 0.0)
    assert placement.joint_offsets_deg == ()
    assert placement.home_deg == (0.0, -60.0, 0.0, -150.0, 0.0, 95.0, 45.0)
    assert scene.cell.table_center_xy_m == (0.5, 0.0)
    assert scene.calibration_marker.position_m == (0.0, 0.0, 0.15)
    assert scene.calibration_marker.radius_m == 0.01
    assert scene.object.color_rgb == (190, 150, 100) and scene.object.marker_radius_m == 0.007
    assert scene.hand.geometry == HandGeometry()


def test_hand_geometry_from_the_scene(tmp_path: Path) -> None:
    """A [hand.geometry] field overrides its default, the others keep theirs, and an unknown
    field is refused naming the section."""
    settings = copy.deepcopy(SETTINGS)
    settings["hand"]["geometry"] = {"tip_marker_up": 0.01}
    geometry = load_scene(write_scene(tmp_path / "scene", settings)).hand.geometry
    assert geometry.tip_marker_up_m == 0.01 and geometry.wrist_marker_m == (-0.105, 0.079)
    settings["hand"]["geometry"] = {"palm": 1.0}
    with pytest.raises(SceneError, match=r"hand\.geometry.*found \['palm'\]"):
        load_scene(write_scene(tmp_path / "other", settings))


def test_a_scene_without_hand_has_no_hand_markers(tmp_path: Path) -> None:
    settings = copy.deepcopy(SETTINGS)
    del settings["hand"]
    scene = load_scene(write_scene(tmp_path / "scene", settings))
    assert scene.hand is None and scene.hand_markers == ()


def arm_urdf(joints: int, link_m: float = 0.15) -> str:
    """A chain of `joints` revolute joints, each `link_m` along z from the one before."""
    links = "".join(f'<link name="l{i}"/>' for i in range(joints + 1))
    chain = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        f'<origin xyz="0 0 {link_m}"/></joint>'
        for i in range(joints)
    )
    return f'<robot name="arm">{links}{chain}</robot>'


def test_urdf_is_found_in_the_given_model_folders(tmp_path: Path) -> None:
    models = tmp_path / "models"
    models.mkdir()
    settings = copy.deepcopy(SETTINGS)
    settings["robots"][0]["urdf"] = "arm.urdf"
    (models / "arm.urdf").write_text(arm_urdf(7), encoding="utf-8")
    root = write_scene(tmp_path / "scene", settings)
    assert load_scene(root, urdf_folders=[models]).robots["left"].urdf == models / "arm.urdf"
    with pytest.raises(SceneError) as raised:
        load_scene(root, urdf_folders=[])
    assert raised.value.field == "robots[0].urdf"
    assert "relative to scene.toml" in str(raised.value) and "'arm.urdf'" in str(raised.value)
    (root / "arm.urdf").write_text((models / "arm.urdf").read_text(), encoding="utf-8")
    assert load_scene(root, urdf_folders=[]).robots["left"].urdf == (root / "arm.urdf").resolve()


def test_a_scene_without_base_rpy_runs_through_the_executor(tmp_path: Path) -> None:
    """`base_rpy` is optional (a KeyError in the executor once): the shipped push_pick_push
    without it (nor `joint_offsets`) replays a carry planned by `pick-push`, its robot at the
    documented defaults."""
    shipped = SAMPLE_DATA / "push_pick_push"
    settings = tomllib.loads((shipped / "scene.toml").read_text(encoding="utf-8"))
    del settings["cell"]["robots"]["left"]["base_rpy"]
    del settings["cell"]["robots"]["left"]["joint_offsets"]
    root = tmp_path / "scene"
    root.mkdir()
    (root / "scene.toml").write_text(tomli_w.dumps(settings), encoding="utf-8")
    for folder in ("calibration", "demonstrations"):
        (root / folder).symlink_to(shipped / folder)
    scene = load_scene(root)
    assert scene.cell.robots["left"].base_rpy_deg == (0.0, 0.0, 0.0)
    poses, segmentation = carry_demonstration((0.45, -0.1), (0.5, 0.1), turn_deg=0.0)
    calibration = Calibration("left", {}, {"left": RobotCalibration(np.eye(4))})
    plugins = PluginManager.discover()
    planner = plugins.get("planner", "pick-push").create()
    plan = planner.plan(scene, calibration, "synthetic", poses, segmentation, lambda *_: None)
    executor = plugins.get("executor", "pybullet").create()
    result = executor.execute(scene, plan, poses, segmentation, lambda *_: None)
    goal = result.goal_errors[0]
    assert goal.position_error_m <= 0.005 and goal.orientation_error_deg <= 2.0, goal


def test_the_scene_package_imports_no_simulator() -> None:
    """The loader is given the model folders; it imports neither the simulator nor its data."""
    package = Path(__file__).parents[1] / "workbench" / "scene"
    for path in package.glob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        names = [alias.name for node in ast.walk(tree) if isinstance(node, ast.Import)
                 for alias in node.names]  # fmt: skip
        names += [node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)]
        assert not [n for n in names if n and n.startswith(("pybullet", "workbench.simulation"))]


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


def test_every_shipped_scene_and_recipe_loads() -> None:
    """The unknown-key, URDF, reach and resolution checks refuse none of the shipped inputs."""
    scenes = sorted(path.parent for path in SAMPLE_DATA.glob("*/scene.toml"))
    assert len(scenes) >= 5
    for root in scenes:
        scene = load_scene(root)
        hands = {robot.gripper.hand_link for robot in scene.robots.values()}  # panda_hand, ...
        assert scene.calibration_marker.link == (hands.pop() if len(hands) == 1 else None)
    for recipe in sorted((SAMPLE_DATA / "recipes").glob("*.toml")):
        load_recipe(recipe)


def test_plugin_tables_are_left_unchecked(tmp_path: Path) -> None:
    """`[plugins.<name>]` may hold anything, kept in `Scene.settings`; a key beside it is
    refused with the valid top-level keys."""
    settings = copy.deepcopy(SETTINGS)
    settings["plugins"] = {"my-tracker": {"anything": [1, {"deep": True}]}}
    scene = load_scene(write_scene(tmp_path / "scene", settings))
    assert scene.settings["plugins"]["my-tracker"]["anything"][1] == {"deep": True}
    settings["my-tracker"] = {"anything": 1}
    with pytest.raises(SceneError, match=r"at the top level, found \['my-tracker'\]$"):
        load_scene(write_scene(tmp_path / "other", settings))


UNKNOWN_KEYS = [
    ("demonstration.translaton", [0.1, 0, 0], "demonstration", "did you mean 'translation'?"),
    ("object.markers.2.colour", [1, 2, 3], "object.markers[2]", "did you mean 'color'?"),
    ("cell.robots.left.bse_position", [0, 0, 0], "cell.robots.left", "'base_position'"),
    ("calibration.marker.offst", [0, 0, 0], "calibration.marker", "did you mean 'offset'?"),
    ("robots.0.urdff", "x.urdf", "robots[0]", "did you mean 'urdf'?"),
    ("cameras.rate", 15, "cameras", "['fps', 'names']"),
]


@pytest.mark.parametrize(("path", "value", "field", "expected"), UNKNOWN_KEYS)
def test_unknown_key_is_named_with_the_valid_ones(
    tmp_path: Path, path: str, value: object, field: str, expected: str
) -> None:
    settings = copy.deepcopy(SETTINGS)
    _setting(path, value)(settings)
    with pytest.raises(SceneError) as raised:
        load_scene(write_scene(tmp_path / "scene", settings))
    assert raised.value.field == field
    assert "expected only fields among" in str(raised.value) and expected in str(raised.value)


def test_recipe_refuses_an_unknown_key() -> None:
    recipe = SAMPLE_DATA / "recipes" / "push_pick_push.toml"
    with pytest.raises(RecipeError, match=r"field 'video'.*\['widht'\]; did you mean 'width'"):
        load_recipe(recipe, {"video.widht": 320})


def test_panda_reach_and_joints_from_its_urdf() -> None:
    """The reach is the sum of the joint origins' lengths from the base to the link (the
    Panda's, as its URDF gives them), plus the marker's offset, with a margin."""
    panda = urdf_folders()[0] / "franka_panda" / "panda.urdf"
    model = read_urdf(panda)
    hand_m = 0.333 + 0.316 + 0.0825 + np.hypot(0.0825, 0.384) + 0.088 + 0.107
    panda_joints = tuple(f"panda_joint{i}" for i in range(1, 8))
    assert model.arm_joints(PANDA_GRIPPER.finger_joints) == panda_joints
    assert model.reach_m("panda_hand") == pytest.approx(hand_m)
    assert model.reach_m() == pytest.approx(hand_m + 0.105)  # to the grasp target
    marker = RobotMarkerSpec("calibration", (0, 0, 0), (0.0, 0.0, 0.15), link="panda_hand")
    robot = RobotSpec("left", panda, "franka_panda/panda.urdf")
    assert robot_reach_m(robot, marker) == pytest.approx(1.1 * (hand_m + 0.15))


def test_robot_csv_within_reach_loads_and_beyond_is_refused(scene_dir: Path) -> None:
    robot_csv = scene_dir / "calibration" / "left" / "robot.csv"
    robot_csv.write_text("\ufeffframe,x,y,z\n1,1.2,0.0,0.5\n", encoding="utf-8")  # with a BOM
    assert load_scene(scene_dir).calibrations["left"].robot_points.positions_m[0, 0] == 1.2
    robot_csv.write_text("frame,x,y,z\n1,1.7,0.0,0.6\n", encoding="utf-8")
    with pytest.raises(SceneError, match=r"reach of 1\.73 m.*in the robot's base frame$"):
        load_scene(scene_dir)


def test_unreadable_scene_toml_is_one_error(scene_dir: Path, monkeypatch) -> None:
    """A permission problem (not testable through chmod by root) is one SceneError."""

    def refuse(path: Path, *args: object, **kwargs: object) -> str:
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(Path, "read_text", refuse)
    with pytest.raises(SceneError, match=r"scene\.toml: cannot be read \(Permission denied\)"):
        load_scene(scene_dir)


def test_urdf_symlinked_into_the_scene_folder_is_followed(scene_dir: Path) -> None:
    """A link placed inside the scene folder is the user's choice; only names leaving the
    folder are refused."""
    panda = urdf_folders()[0] / "franka_panda" / "panda.urdf"
    (scene_dir / "arm.urdf").symlink_to(panda)
    settings = tomllib.loads((scene_dir / "scene.toml").read_text(encoding="utf-8"))
    settings["robots"][0]["urdf"] = "./models/../arm.urdf"
    (scene_dir / "scene.toml").write_text(tomli_w.dumps(settings), encoding="utf-8")
    assert load_scene(scene_dir).robots["left"].urdf == panda.resolve()


HOSTILE_NAMES = ["", ".", "..", "../..", "/etc/passwd", "a/../../b", ".hidden", "a\\..\\b",
                 " ", "\x00", "-rf", "...", "name.", "名前", "x" * 300, "a b/c"]  # fmt: skip


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_run_folder_name_stays_one_component_under_runs(name: str) -> None:
    folder = run_folder_name(name)
    assert folder and folder not in (".", "..") and not folder.startswith((".", "-"))
    assert "/" not in folder and "\\" not in folder and "\x00" not in folder
    assert len(folder) <= 64 and Path(folder).name == folder
    assert (Path("runs") / folder).resolve().parent == Path("runs").resolve()


def test_run_folder_name_keeps_a_plain_name() -> None:
    assert run_folder_name("push_pick_push") == "push_pick_push"
    assert run_folder_name("push pick/push") == "push-pick-push"
    assert run_folder_name("..") == "scene"


@pytest.mark.parametrize(
    ("content", "expected"),
    [(None, "expected a file, found a folder"), (b"\xff\xfe{}", "expected UTF-8 text")],
    ids=["folder", "UTF-16"],
)
def test_run_folder_readers_name_the_file(tmp_path: Path, content: bytes | None, expected) -> None:
    """read_json and read_csv: one DataFileError naming the file, a byte order mark read past."""
    for name in ("x.json", "x.csv"):
        path = tmp_path / name
        path.mkdir() if content is None else path.write_bytes(content)
        with pytest.raises(DataFileError, match=f"{name}: {expected}"):
            read_json(path) if name.endswith("json") else read_csv(path, ("a",))
    (tmp_path / "bom.json").write_bytes(b"\xef\xbb\xbf[1]")
    assert read_json(tmp_path / "bom.json") == [1]
