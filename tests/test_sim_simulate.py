"""simulate_scene on a tiny recipe: layout, frame counts, robot.csv, determinism, errors."""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import tomllib
from pathlib import Path

import numpy as np
import pybullet
import pytest
from scipy.spatial.transform import Rotation

from workbench.errors import SceneError
from workbench.framework.cli import main
from workbench.scene import load_scene
from workbench.simulation import CellConfig, RecipeError, build_cell, load_recipe, simulate_scene
from workbench.simulation.simulate import interpolated, interpolated_pose
from workbench.simulation.video import FrameWriter, read_frames
from workbench.vision.blobs import ColourMatch
from workbench.vision.charuco import read_timestamps
from workbench.vision.sync import offsets_of_recording

TINY_RECIPE = """
name = "tiny"
seed = 5

[video]
width = 96
height = 64
fps = 10.0
codec = "mp4v"

[lighting]
shadow = false

[[cameras]]
name = "cam0"
eye = [1.15, -0.6, 1.45]
target = [0.5, 0.0, 0.8]

[[cameras]]
name = "cam1"
eye = [0.85, 0.75, 1.5]
target = [0.5, 0.0, 0.8]

[[robots]]
name = "left"
base_position = [0.0, 0.0, 0.625]
grid_center = [0.5, 0.0, 0.2]
grid_extent = [0.2, 0.2, 0.1]

[calibration]
grid_n = 2
rest_frames = 2
move_s = 0.2

[object]
size = [0.05, 0.06, 0.08]
start = { position = [0.45, -0.1] }
markers = [
  { name = "red", color = [230, 30, 30], position = [0.0, 0.0, 0.04] },
  { name = "green", color = [30, 200, 50], position = [0.025, 0.0, 0.0] },
  { name = "blue", color = [30, 70, 235], position = [0.0, -0.03, 0.0] },
]

[hand]
markers = [{ name = "thumb", color = [20, 220, 220] }]

[[demonstrations]]
name = "demo"
steps = [
  { kind = "rest", frames = 2 },
  { kind = "slide", to = [0.5, -0.05], turn = 20.0, duration = 0.4 },
  { kind = "rest", frames = 2 },
  { kind = "carry", to = [0.5, 0.1], lift = 0.08, duration = 0.4 },
]
"""


def _tiny_recipe(tmp_path: Path, text: str = TINY_RECIPE) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


def _digest(folder: Path) -> dict[str, str]:
    return {
        str(f.relative_to(folder)): hashlib.sha256(f.read_bytes()).hexdigest()
        for f in sorted(folder.rglob("*"))
        if f.is_file()
    }


@pytest.fixture(scope="module")
def tiny_scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny recipe rendered through the `workbench simulate` command."""
    tmp_path = tmp_path_factory.mktemp("tiny")
    assert main(["simulate", str(_tiny_recipe(tmp_path)), str(tmp_path / "scene")]) == 0
    return tmp_path / "scene"


def test_the_scene_loads_as_a_valid_scene_folder(tiny_scene: Path) -> None:
    scene = load_scene(tiny_scene)
    assert scene.camera_names == ("cam0", "cam1")
    assert [marker.name for marker in scene.hand_markers] == ["thumb"]
    assert len(scene.calibrations["left"].robot_points.frames) == 8 * 2  # 2x2x2 grid, 2 rests
    assert scene.demonstrations["demo"].frame_count > 0


def test_simulate_refuses_an_existing_folder(tiny_scene: Path, capsys) -> None:
    assert main(["simulate", "no-such-recipe.toml", str(tiny_scene)]) == 2
    assert "already exists" in capsys.readouterr().err


def test_layout_follows_the_scene_contract(tiny_scene: Path) -> None:
    expected = {
        "scene.toml",
        "calibration/left/cam0.mp4",
        "calibration/left/cam1.mp4",
        "calibration/left/robot.csv",
        "demonstrations/demo/cam0.mp4",
        "demonstrations/demo/cam1.mp4",
        "truth/cameras.json",
        "truth/robots.json",
        "truth/scene.json",
        "truth/calibration/left/markers.csv",
        "truth/calibration/left/visibility.csv",
        "truth/demo/poses.csv",
        "truth/demo/labels.csv",
        "truth/demo/markers.csv",
        "truth/demo/visibility.csv",
        "truth/demo/gripper.csv",
    }
    assert set(_digest(tiny_scene)) == expected
    scene = tomllib.loads((tiny_scene / "scene.toml").read_text())
    assert scene["cameras"] == {"names": ["cam0", "cam1"], "fps": 10.0}
    assert scene["calibration"]["reference_robot"] == "left"
    assert scene["object"]["shape"] == "box"
    assert scene["cell"]["robots"]["left"]["base_position"] == [0.0, 0.0, 0.625]
    assert not list(tiny_scene.parent.glob(".scene.*"))


def test_cameras_have_equal_frame_counts(tiny_scene: Path) -> None:
    for recording in ["calibration/left", "demonstrations/demo"]:
        counts = [
            sum(1 for _ in read_frames(tiny_scene / recording / f"{c}.mp4"))
            for c in ("cam0", "cam1")
        ]
        assert counts[0] == counts[1] > 0
    labels = (tiny_scene / "truth/demo/labels.csv").read_text().splitlines()
    assert len(labels) - 1 == counts[0]


def test_robot_csv_lists_every_rest_frame(tiny_scene: Path) -> None:
    with (tiny_scene / "calibration/left/robot.csv").open() as stream:
        rows = list(csv.DictReader(stream))
    assert list(rows[0]) == ["frame", "x", "y", "z"]
    assert len(rows) == 2**3 * 2
    with (tiny_scene / "truth/calibration/left/markers.csv").open() as stream:
        rest_frames = [row["frame"] for row in csv.DictReader(stream) if row["rest"] == "1"]
    assert [row["frame"] for row in rows] == rest_frames


def test_same_seed_gives_identical_files(tiny_scene: Path, tmp_path: Path) -> None:
    again = simulate_scene(_tiny_recipe(tmp_path), tmp_path / "again")
    assert _digest(again) == _digest(tiny_scene)


def test_png_frames_and_progress(tmp_path: Path) -> None:
    calls: list[tuple[str, int, int]] = []
    scene = simulate_scene(
        _tiny_recipe(tmp_path),
        tmp_path / "png",
        progress=lambda label, done, total: calls.append((label, done, total)),
        overrides={"video.codec": "png", "calibration.grid_n": 2, "calibration.rest_frames": 1},
    )
    frames = sorted(p.name for p in (scene / "demonstrations/demo/cam1").iterdir())
    assert frames[0] == "000000.png"
    assert len(frames) == len(list((scene / "demonstrations/demo/cam0").iterdir()))
    assert {label for label, _, _ in calls} == {"calibration/left", "demonstrations/demo"}
    assert all(done <= total for _, done, total in calls)


def test_interrupted_render_leaves_nothing(tmp_path: Path) -> None:
    def interrupt(label: str, done: int, total: int) -> None:
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        simulate_scene(_tiny_recipe(tmp_path), tmp_path / "cut", progress=interrupt)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.toml"]


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("eye = [1.15, -0.6, 1.45]", "eye = [1.15, -0.6]", "cameras[0].eye"),
        ("color = [230, 30, 30]", "color = [300, 30, 30]", "object.markers[0].color"),
        ('codec = "mp4v"', 'codec = "h265"', "video.codec"),
        ("size = [0.05, 0.06, 0.08]", "size = [0.05, 0.09, 0.08]", "object.size"),
        ("grid_center = [0.5, 0.0, 0.2]", "grid_center = [1.5, 0.0, 0.2]", "robots[0].grid_center"),
        ('kind = "slide"', 'kind = "fly"', "demonstrations[0].steps[1].kind"),
        (
            "target = [0.5, 0.0, 0.8]",
            "target = [0.5, 0.0, 0.8]\ndistortion = [-0.3]",
            "cameras[0].distortion",
        ),
        (
            "target = [0.5, 0.0, 0.8]",
            "target = [0.5, 0.0, 0.8]\nwhite_balance = [1, 0, 1]",
            "cameras[0].white_balance",
        ),
        (
            "target = [0.5, 0.0, 0.8]",
            "target = [0.5, 0.0, 0.8]\nexposure_frames = 2.0",
            "cameras[0].exposure_frames",
        ),
        (
            "target = [0.5, 0.0, 0.8]",
            "target = [0.5, 0.0, 0.8]\nlight_flicker = [1.5, 2.0]",
            "cameras[0].light_flicker",
        ),
        ('codec = "mp4v"', 'codec = "mp4v"\ntimestamps = 1', "video.timestamps"),
        ('name = "left"', 'name = "left"\ngripper = "kuka"', "robots[0].gripper"),
        ('name = "left"', 'name = "left"\ngripper = { hand = "hand" }', "robots[0].gripper.finger"),
    ],
)
def test_malformed_recipe_names_file_and_field(
    tmp_path: Path, old: str, new: str, field: str
) -> None:
    assert old in TINY_RECIPE
    recipe = _tiny_recipe(tmp_path, TINY_RECIPE.replace(old, new, 1))
    with pytest.raises(RecipeError) as caught:
        simulate_scene(recipe, tmp_path / "bad")
    assert str(recipe) in str(caught.value)
    assert field in str(caught.value)
    assert isinstance(caught.value, ValueError)
    assert not (tmp_path / "bad").exists()


def test_cell_moves_with_offsets_and_reports_commanded_kinematics(tmp_path: Path) -> None:
    offsets_deg = [0.3, -0.25, 0.2, -0.3, 0.25, -0.25, 0.35]
    recipe = load_recipe(_tiny_recipe(tmp_path), {"robots.0.joint_offsets": offsets_deg})
    client = pybullet.connect(pybullet.DIRECT)
    try:
        cell = build_cell(CellConfig.from_recipe(recipe), client)
        robot = cell.robots["left"]
        commanded = np.radians([10.0, -30.0, 5.0, -120.0, 0.0, 95.0, 45.0])
        cell.reset_robot("left", commanded)
        seen = cell.T_world_from_hand("left") @ np.r_[robot.marker_offset_m, 1.0]
        true = robot.T_world_from_robot @ np.r_[robot.true_marker_m(commanded), 1.0]
        assert np.allclose(seen, true, atol=1e-9)
        error_m = np.linalg.norm(
            robot.true_marker_m(commanded) - robot.reported_marker_m(commanded)
        )
        assert 0.002 < error_m < 0.01
        T = robot.kinematics.T_robot_from_hand(commanded)
        solved = robot.kinematics.angles_for_hand(T, commanded + 0.05)
        assert np.allclose(robot.kinematics.T_robot_from_hand(solved)[:3, 3], T[:3, 3], atol=1e-4)
        cell.close()
    finally:
        pybullet.disconnect(client)


def test_cell_from_the_loaded_scene_is_the_rendered_cell(tiny_scene: Path) -> None:
    scene = load_scene(tiny_scene)
    robots = json.loads((tiny_scene / "truth/robots.json").read_text())["robots"]
    client = pybullet.connect(pybullet.DIRECT)
    try:
        cell = build_cell(CellConfig.from_scene(scene), client)
        T = cell.robots["left"].T_world_from_robot
        assert np.allclose(T, robots["left"]["T_world_from_robot"], atol=1e-7)
        assert sorted(cell.carton_markers) == ["blue", "green", "red"]
        cell.close()
    finally:
        pybullet.disconnect(client)


def test_cell_refuses_a_scene_without_the_stock_table(tiny_scene: Path) -> None:
    scene = load_scene(tiny_scene)
    tall = dataclasses.replace(scene.cell, table_height_m=0.7)
    with pytest.raises(SceneError) as raised:
        CellConfig.from_scene(dataclasses.replace(scene, cell=tall))
    assert raised.value.file == tiny_scene.resolve() / "scene.toml"
    assert raised.value.field == "cell.table" and "height 0.625" in str(raised.value)
    with pytest.raises(SceneError, match=r"\[cell\]"):
        CellConfig.from_scene(dataclasses.replace(scene, cell=None))


@pytest.fixture(scope="module")
def offset_scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny recipe in PNG frames without noise, cam1 a copy of cam0 started one frame late,
    with timestamps."""
    tmp_path = tmp_path_factory.mktemp("offset")
    text = TINY_RECIPE.replace("eye = [0.85, 0.75, 1.5]", "eye = [1.15, -0.6, 1.45]")
    text = text.replace(
        "target = [0.5, 0.0, 0.8]\n\n[[robots]]",
        "target = [0.5, 0.0, 0.8]\nstart_offset_frames = 1.0\n\n[[robots]]",
    )
    overrides = {"video.codec": "png", "video.noise_sigma": 0.0, "video.timestamps": True}
    return simulate_scene(_tiny_recipe(tmp_path, text), tmp_path / "scene", overrides=overrides)


def test_a_start_offset_samples_the_world_later(offset_scene: Path) -> None:
    folder = offset_scene / "demonstrations/demo"
    first = list(read_frames(folder / "cam0"))
    late = list(read_frames(folder / "cam1"))
    assert len(first) == len(late)
    moving = [k for k in range(len(first) - 1) if np.any(first[k] != first[k + 1])]
    assert moving
    for k in range(len(first) - 1):
        assert np.array_equal(late[k], first[k + 1])
    cameras = json.loads((offset_scene / "truth/cameras.json").read_text())["cameras"]
    assert [cameras[c]["start_offset_frames"] for c in ("cam0", "cam1")] == [0.0, 1.0]


def test_timestamps_beside_every_recording(offset_scene: Path) -> None:
    for recording in ("demonstrations/demo", "calibration/left"):
        times = read_timestamps(offset_scene / recording / "timestamps.csv")
        count = len(list((offset_scene / recording / "cam0").iterdir()))
        frames = np.arange(count)
        assert times["cam0"] == pytest.approx(frames / 10.0)
        assert times["cam1"] == pytest.approx((frames + 1.0) / 10.0)
    assert not (offset_scene / "timestamps.csv").exists()
    scene = load_scene(offset_scene)
    demo = scene.demonstrations["demo"]
    assert demo.frame_times_s["cam1"] - demo.frame_times_s["cam0"] == pytest.approx(0.1)
    assert scene.calibrations["left"].frame_times_s["cam0"][1] == pytest.approx(0.1)
    colour = ColourMatch.from_rgb(scene.calibration_marker.color_rgb)
    offsets = offsets_of_recording(scene.calibrations["left"], colour, scene.fps)
    assert offsets == pytest.approx({"cam0": 0.0, "cam1": 1.0})


def test_without_timestamps_the_cameras_have_no_frame_times(tiny_scene: Path) -> None:
    scene = load_scene(tiny_scene)
    assert scene.demonstrations["demo"].frame_times_s is None
    assert scene.calibrations["left"].frame_times_s is None


@pytest.mark.parametrize("codec", ["mp4v", "h264"])
def test_a_lower_bitrate_gives_a_smaller_lossier_video(tmp_path: Path, codec: str) -> None:
    """Either codec, read back by OpenCV frame for frame: fewer bytes and larger errors at a
    lower bitrate."""
    rng = np.random.default_rng(2)
    base = rng.integers(0, 255, (64, 96, 3)).astype(np.uint8)
    frames = [np.roll(base, k, axis=1) for k in range(10)]
    sizes, errors = [], []
    for bitrate in (20.0, 2000.0):
        path = tmp_path / f"b{bitrate:.0f}.mp4"
        writer = FrameWriter(path, codec, 10.0, (96, 64), 90, bitrate)
        for frame in frames:
            writer.write(frame)
        writer.close()
        sizes.append(path.stat().st_size)
        decoded = list(read_frames(path))
        errors.append(
            np.mean(
                [np.abs(a.astype(float) - b).mean() for a, b in zip(decoded, frames, strict=True)]
            )
        )
    assert sizes[0] < 0.7 * sizes[1]
    assert errors[0] > errors[1]


def test_poses_between_frames_turn_and_move_halfway() -> None:
    first, second = np.eye(4), np.eye(4)
    second[:3, :3] = Rotation.from_euler("z", 40, degrees=True).as_matrix()
    second[:3, 3] = [0.1, 0.0, 0.2]
    between = interpolated_pose([first, second, None], 0.25)
    assert Rotation.from_matrix(between[:3, :3]).as_euler("xyz", degrees=True)[2] == (
        pytest.approx(10.0)
    )
    assert between[:3, 3] == pytest.approx([0.025, 0.0, 0.05])
    assert interpolated_pose([first, second, None], 1.0) is second
    assert interpolated_pose([first, second, None], 1.4) is second
    assert interpolated_pose([first, second, None], 1.6) is None
    assert interpolated_pose([first, second, None], -3.0) is first
    assert interpolated(np.array([0.0, 2.0, 4.0]), 1.5) == pytest.approx(3.0)
