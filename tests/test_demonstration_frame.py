"""The operator-to-robot workspace transform: scene.toml's `[demonstration]` section, the
path transforms, and a reconstruction at a bench calibrated in its own frame."""

from __future__ import annotations

import copy
import dataclasses
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from scenes import SETTINGS, write_scene
from scipy.spatial.transform import Rotation

from workbench.errors import SceneError, StageError
from workbench.framework.pipeline import Pipeline
from workbench.framework.plugins import PluginManager
from workbench.framework.runfolder import RunFolder
from workbench.geometry import rotation_angle_deg, transform_from_rotation_translation
from workbench.model import Calibration, MarkerPath, PosePath
from workbench.scene import Scene, load_scene
from workbench.vision import dlt
from workbench.vision.calibrate import projection_matrix

BENCH_RPY_DEG = (3.0, -2.0, 40.0)
BENCH_TRANSLATION_M = (0.2, 0.15, 0.05)
BENCH_SECTION = (
    "\n[demonstration]\n"
    f"rotation_rpy_deg = {list(BENCH_RPY_DEG)}\n"
    f"translation = {list(BENCH_TRANSLATION_M)}\n"
)
RZ90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def _rotation_xyz(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """Extrinsic x, y, z rotation by hand: Rz(yaw) Ry(pitch) Rx(roll)."""
    a, b, c = np.radians([roll_deg, pitch_deg, yaw_deg])
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rz = np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _scene_with(tmp_path: Path, demonstration: object) -> Path:
    settings = copy.deepcopy(SETTINGS)
    settings["demonstration"] = demonstration
    return write_scene(tmp_path / "scene", settings)


def test_no_section_is_identity(scene_dir: Path) -> None:
    np.testing.assert_array_equal(load_scene(scene_dir).T_ref_from_demonstration, np.eye(4))


def test_rotation_and_translation_give_the_transform(tmp_path: Path) -> None:
    section = {"rotation_rpy_deg": [0.0, 0.0, 90.0], "translation": [0.3, -0.1, 0.0]}
    transform = load_scene(_scene_with(tmp_path, section)).T_ref_from_demonstration
    expected = np.eye(4)
    expected[:3, :3] = RZ90
    expected[:3, 3] = [0.3, -0.1, 0.0]
    np.testing.assert_allclose(transform, expected, atol=1e-15)


def test_rotation_angles_are_extrinsic_xyz(tmp_path: Path) -> None:
    section = {"rotation_rpy_deg": list(BENCH_RPY_DEG)}
    transform = load_scene(_scene_with(tmp_path, section)).T_ref_from_demonstration
    np.testing.assert_allclose(transform[:3, :3], _rotation_xyz(*BENCH_RPY_DEG), atol=1e-15)
    np.testing.assert_array_equal(transform[:3, 3], 0.0)


def test_translation_alone_keeps_the_rotation(tmp_path: Path) -> None:
    transform = load_scene(
        _scene_with(tmp_path, {"translation": [1, 2, 3]})
    ).T_ref_from_demonstration
    np.testing.assert_array_equal(transform[:3, :3], np.eye(3))
    np.testing.assert_array_equal(transform[:3, 3], [1.0, 2.0, 3.0])


MALFORMED = [
    ({"rotation_rpy_deg": [0.0, 90.0]}, "demonstration.rotation_rpy_deg", "3 numbers"),
    ({"rotation_rpy_deg": [0.0, "x", 0.0]}, "demonstration.rotation_rpy_deg", "3 numbers"),
    ({"rotation_rpy_deg": 90.0}, "demonstration.rotation_rpy_deg", "3 numbers"),
    ({"translation": [0.1, 0.2, 0.3, 0.4]}, "demonstration.translation", "3 numbers"),
    ({"translation": [0.1, True, 0.3]}, "demonstration.translation", "3 numbers"),
    ([1, 2, 3], "demonstration", "a table"),
]


@pytest.mark.parametrize(("section", "field", "expected"), MALFORMED)
def test_malformed_section_is_named(
    tmp_path: Path, section: object, field: str, expected: str
) -> None:
    root = _scene_with(tmp_path, section)
    with pytest.raises(SceneError) as raised:
        load_scene(root)
    assert raised.value.file == root / "scene.toml"
    assert raised.value.field == field
    assert expected in str(raised.value)


QUARTER_TURN = transform_from_rotation_translation(RZ90, [1.0, 2.0, 3.0])


def test_the_dlt_calibrator_refuses_a_scene_filmed_at_a_bench(tmp_path: Path) -> None:
    """`dlt` calibrates in the robot's frame; a bench's cameras need the bench's frame."""
    scene = load_scene(_scene_with(tmp_path, {"translation": [0.3, -0.1, 0.0]}))
    folder = RunFolder(tmp_path / "run")
    folder.start(scene.root)
    with pytest.raises(StageError, match=r"calibrator 'dlt': .*separate bench") as raised:
        Pipeline(PluginManager.discover()).run_stage("calibrator", scene, folder)
    assert isinstance(raised.value.__cause__, SceneError)
    assert raised.value.__cause__.field == "demonstration"
    assert not folder.calibration_path.exists()


def test_marker_path_moves_placed_points_only() -> None:
    nan = [np.nan] * 3
    markers = MarkerPath(
        ["a", "b"],
        [0, 1],
        [[[1.0, 0.0, 0.0], nan], [[0.0, 2.0, 1.0], [0.5, 0.0, -1.0]]],
        [[0.1, np.nan], [np.nan, 0.2]],
        [[True, False], [False, True]],
        [[0.001, np.nan], [np.nan, 0.002]],
        [[False, False], [True, False]],
    )
    moved = markers.transformed(QUARTER_TURN)
    expected = [[[1.0, 3.0, 3.0], nan], [[-1.0, 2.0, 4.0], [1.0, 2.5, 2.0]]]
    np.testing.assert_allclose(moved.positions_m, expected, atol=1e-15)
    assert moved == dataclasses.replace(markers, positions_m=moved.positions_m)


def test_pose_path_moves_valid_poses_only() -> None:
    x_quarter = Rotation.from_euler("x", 90, degrees=True).as_quat()
    poses = PosePath(
        [0, 1, 2],
        [0.0, 0.1, 0.2],
        [[1.0, 0.0, 0.0], [np.nan] * 3, [0.0, 0.0, 1.0]],
        [[0.0, 0.0, 0.0, 1.0], [np.nan] * 4, x_quarter],
        [True, False, True],
    )
    moved = poses.transformed(QUARTER_TURN)
    np.testing.assert_allclose(moved.positions_m[[0, 2]], [[1.0, 3.0, 3.0], [1.0, 2.0, 4.0]])
    rotations = Rotation.from_quat(moved.quaternions_xyzw[[0, 2]]).as_matrix()
    z_then_x = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # Rz90 Rx90
    np.testing.assert_allclose(rotations, [RZ90, z_then_x], atol=1e-12)
    assert np.isnan(moved.positions_m[1]).all() and np.isnan(moved.quaternions_xyzw[1]).all()
    np.testing.assert_array_equal(moved.valid, poses.valid)
    np.testing.assert_array_equal(moved.times_s, poses.times_s)


def test_identity_leaves_paths_unchanged() -> None:
    poses = PosePath([0], [0.0], [[0.1, 0.2, 0.3]], [[0.0, 0.0, 0.0, 1.0]], [True])
    assert poses.transformed(np.eye(4)) == poses


def _bench_calibration(calibration: Calibration, T_ab: np.ndarray) -> Calibration:
    """The cameras of `calibration` (frame a) expressed in frame b: P_b = P_a T_ab. The robot
    transforms stay in frame a: the reconstructor reads only the cameras."""
    cameras = {
        name: dataclasses.replace(camera, dlt=dlt.dlt_from_matrix(projection_matrix(camera) @ T_ab))
        for name, camera in calibration.cameras.items()
    }
    return dataclasses.replace(calibration, cameras=cameras)


def _bench_scene(source: Path, root: Path, section: str) -> Scene:
    """A copy of the scene `source` at `root` (recordings linked) with `section` appended."""
    root.mkdir()
    text = (source / "scene.toml").read_text(encoding="utf-8")
    (root / "scene.toml").write_text(text + section, encoding="utf-8")
    for name in ("calibration", "demonstrations", "truth"):
        (root / name).symlink_to(source / name, target_is_directory=True)
    return load_scene(root)


@pytest.fixture(scope="module")
def bench_runs(
    reconstructed: Callable[[str], tuple[Scene, RunFolder]],
    tmp_path_factory: pytest.TempPathFactory,
) -> dict[str, tuple[Scene, RunFolder]]:
    """push_pick_push reconstructed in frame a ("identity"), and from the same tracks with
    cameras calibrated in frame b, with the `[demonstration]` section ("bench") and without
    it ("unmapped")."""
    scene, identity = reconstructed("push_pick_push")
    T_ab = transform_from_rotation_translation(
        Rotation.from_euler("xyz", BENCH_RPY_DEG, degrees=True).as_matrix(), BENCH_TRANSLATION_M
    )
    calibration = _bench_calibration(Calibration.load(identity.calibration_path), T_ab)
    runs = {"identity": (scene, identity)}
    for name, section in (("bench", BENCH_SECTION), ("unmapped", "")):
        base = tmp_path_factory.mktemp(f"demonstration-{name}")
        bench = _bench_scene(scene.root, base / "scene", section)
        folder = RunFolder(base / "run")
        folder.start(bench.root)
        calibration.save(folder.calibration_path)
        for demo in bench.demonstrations:
            tracks = folder.demo_path(demo, "tracks.npz")
            tracks.parent.mkdir()
            shutil.copy(identity.demo_path(demo, "tracks.npz"), tracks)
        Pipeline(PluginManager.discover()).run_stage("reconstructor", bench, folder)
        runs[name] = bench, folder
    return runs


def _paths(run: RunFolder, demo: str) -> tuple[MarkerPath, PosePath]:
    markers = MarkerPath.load(run.demo_path(demo, "markers.csv"))
    return markers, PosePath.load(run.demo_path(demo, "poses.csv"))


def _compared(
    bench_runs: dict[str, tuple[Scene, RunFolder]], other: str
) -> Iterator[tuple[MarkerPath, PosePath, MarkerPath, PosePath]]:
    """Per demonstration: the identity run's markers and poses, then the run `other`'s."""
    scene, identity = bench_runs["identity"]
    for demo in scene.demonstrations:
        yield *_paths(identity, demo), *_paths(bench_runs[other][1], demo)


def test_bench_reconstruction_matches_the_robot_frame(
    bench_runs: dict[str, tuple[Scene, RunFolder]],
) -> None:
    for markers, poses, bench_markers, bench_poses in _compared(bench_runs, "bench"):
        np.testing.assert_array_equal(bench_poses.valid, poses.valid)
        assert poses.valid.mean() > 0.9
        valid = poses.valid
        offsets = np.linalg.norm(bench_poses.positions_m[valid] - poses.positions_m[valid], axis=1)
        assert offsets.max() < 1e-9  # 6e-10 m: round-off
        turns = rotation_angle_deg(
            Rotation.from_quat(poses.quaternions_xyzw[valid]).as_matrix(),
            Rotation.from_quat(bench_poses.quaternions_xyzw[valid]).as_matrix(),
        )
        assert turns.max() < 1.5e-6  # 1e-6 degrees
        np.testing.assert_array_equal(bench_markers.valid, markers.valid)
        np.testing.assert_array_equal(bench_markers.estimated, markers.estimated)
        placed = markers.valid | markers.estimated
        gaps = np.linalg.norm(bench_markers.positions_m - markers.positions_m, axis=-1)
        assert gaps[placed].max() < 1e-9
        assert np.isnan(bench_markers.positions_m[~placed]).all()


def test_without_the_section_the_bench_reconstruction_is_far_off(
    bench_runs: dict[str, tuple[Scene, RunFolder]],
) -> None:
    for markers, poses, unmapped_markers, unmapped_poses in _compared(bench_runs, "unmapped"):
        both = poses.valid & unmapped_poses.valid
        assert both.any()
        offsets = np.linalg.norm(unmapped_poses.positions_m[both] - poses.positions_m[both], axis=1)
        assert offsets.min() > 0.1
        placed = markers.valid & unmapped_markers.valid
        gaps = np.linalg.norm(unmapped_markers.positions_m - markers.positions_m, axis=-1)
        assert gaps[placed].min() > 0.1
