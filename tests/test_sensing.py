"""The replay's carton sensing (plugins/replay/sensing.py): exact, and as the vision stage sees."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
from scipy.spatial.transform import Rotation
from stage_cache import PERCEPTION, StageCache

from workbench.errors import PluginError
from workbench.framework.plugins import PluginManager
from workbench.framework.runfolder import RunFolder
from workbench.grading.replay import graded_against_truth, world_of
from workbench.model import Plan, PosePath, ReplayResult, Segmentations
from workbench.scene import load_scene
from workbench.simulation.cell import Cell, CellConfig, build_cell
from workbench_plugins.replay.sensing import VISION_NOISE, CartonSensor

SHORT_SCENE = Path(__file__).parent / "fixtures" / "scenes" / "short_push"
PERIOD_S = VISION_NOISE.frame_period_s
QUIET = dataclasses.replace(
    VISION_NOISE, position_sd_m=(0.0,) * 3, rotation_sd_rad=(0.0,) * 3, hiding_m=0.0
)


@pytest.fixture(scope="module")
def cell() -> Iterator[Cell]:
    """The short scene's simulated cell, the carton resting on the table."""
    client = p.connect(p.DIRECT)
    built = build_cell(CellConfig.from_scene(load_scene(SHORT_SCENE)), client)
    yield built
    built.close()
    p.disconnect(client)


def _carton_at(cell: Cell, x_m: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x_m, 0.0, 0.7)
    cell.set_carton_pose(T)
    return cell.T_world_from_carton()


def _robot(cell: Cell) -> str:
    return next(iter(cell.robots))


def test_exact_sensing_is_the_cells_pose(cell: Cell) -> None:
    sensor = CartonSensor(cell, "exact")
    for x_m in (0.4, 0.5):
        true = _carton_at(cell, x_m)
        sensor.capture(x_m)
        assert np.array_equal(sensor.T_world_from_carton(_robot(cell)), true)


def test_vision_sees_one_frame_late_and_holds_between_frames(cell: Cell) -> None:
    sensor, robot = CartonSensor(cell, "vision", noise=QUIET), _robot(cell)
    first = _carton_at(cell, 0.40)
    sensor.capture(0.0)
    np.testing.assert_allclose(sensor.T_world_from_carton(robot), first, atol=1e-12)
    second = _carton_at(cell, 0.45)
    sensor.capture(PERIOD_S)
    np.testing.assert_allclose(sensor.T_world_from_carton(robot), first, atol=1e-12)
    _carton_at(cell, 0.50)
    sensor.capture(1.5 * PERIOD_S)  # between frames: nothing new is taken or delivered
    np.testing.assert_allclose(sensor.T_world_from_carton(robot), first, atol=1e-12)
    sensor.capture(2 * PERIOD_S)
    np.testing.assert_allclose(sensor.T_world_from_carton(robot), second, atol=1e-12)


def _errors(cell: Cell, seed: int, frames: int) -> np.ndarray:
    """Position (m) and rotation vector (rad) errors [frames, 6] of the seen resting carton."""
    true = _carton_at(cell, 0.45)
    sensor, robot = CartonSensor(cell, "vision", seed), _robot(cell)
    errors = []
    for frame in range(frames):
        sensor.capture(frame * PERIOD_S)
        seen = sensor.T_world_from_carton(robot)
        rotation = Rotation.from_matrix(seen[:3, :3] @ true[:3, :3].T).as_rotvec()
        errors.append([*(seen[:3, 3] - true[:3, 3]), *rotation])
    return np.array(errors)


def test_vision_noise_has_the_declared_spread_and_correlation(cell: Cell) -> None:
    """Far from every robot (no losses): over 20000 frames the per-axis spread is the declared
    one within 15% (about 400 independent samples at this correlation: 4% expected), the lag-1
    correlation within 0.03. The cell's reference robot stands at the world's orientation."""
    errors = _errors(cell, 7, 20000)
    declared = np.array([*VISION_NOISE.position_sd_m, *VISION_NOISE.rotation_sd_rad])
    np.testing.assert_allclose(errors.std(axis=0), declared, rtol=0.15)
    assert np.all(np.abs(errors.mean(axis=0)) <= 0.3 * declared)
    centred = errors - errors.mean(axis=0)
    lag = np.sum(centred[1:] * centred[:-1], axis=0) / np.sum(centred**2, axis=0)
    rho = np.repeat([VISION_NOISE.position_correlation, VISION_NOISE.rotation_correlation], 3)
    np.testing.assert_allclose(lag, rho, atol=0.03)


def test_vision_holds_the_last_look_while_the_gripper_hides_the_markers(cell: Cell) -> None:
    hidden = dataclasses.replace(QUIET, hiding_m=10.0, loss_start=1.0, loss_stay=1.0)
    sensor, robot = CartonSensor(cell, "vision", noise=hidden), _robot(cell)
    first = _carton_at(cell, 0.40)
    sensor.capture(0.0)  # resting in view before the replay: seen
    for frame in range(1, 6):
        _carton_at(cell, 0.40 + 0.01 * frame)
        sensor.capture(frame * PERIOD_S)
        np.testing.assert_allclose(sensor.T_world_from_carton(robot), first, atol=1e-12)


def test_vision_is_deterministic_for_a_seed(cell: Cell) -> None:
    assert np.array_equal(_errors(cell, 3, 50), _errors(cell, 3, 50))
    assert not np.array_equal(_errors(cell, 3, 50), _errors(cell, 4, 50))


def test_an_unknown_sensing_mode_is_refused(cell: Cell) -> None:
    with pytest.raises(PluginError, match=r"feedback_sensing: expected one of .*'camera'"):
        CartonSensor(cell, "camera")


def _replay(run: RunFolder, sensing: str) -> ReplayResult:
    scene = load_scene(SHORT_SCENE)
    poses = PosePath.load(run.demo_path("demo", "poses.csv"))
    segmentation = Segmentations.load(run.segments_path)["demo"]
    plan = Plan.load(run.plan_path("demo"))
    world = world_of(scene.root, "demo", poses)
    executor = (
        PluginManager.discover().get("executor", "pybullet").create({"feedback_sensing": sensing})
    )
    result = executor.execute(scene, plan, poses, segmentation, lambda *_: None, world=world)
    return graded_against_truth(dataclasses.replace(result, world=world), scene.root)


def test_a_replay_steered_by_vision_reaches_the_true_goal_and_says_so(tmp_path: Path) -> None:
    """The short push replayed with vision sensing. Bound: the exact-sensing replay's error
    plus the sensed pose's 95th-percentile error (1.14 mm, 1.2 deg; the feedback can do no
    better than it sees), within the goals (5 mm, 3 deg): 0.50 mm, 0.35 deg (exact: 1.0 mm,
    2.4 deg). Replayed again, the same path."""
    scene = load_scene(SHORT_SCENE)
    entry = StageCache().run(scene, (*PERCEPTION, "segmenter", "planner"), {})
    run = RunFolder(entry)
    vision, exact = _replay(run, "vision"), _replay(run, "exact")
    assert (vision.feedback_sensing, exact.feedback_sensing) == ("vision", "exact")
    again = _replay(run, "vision").path
    assert np.array_equal(again.positions_m, vision.path.positions_m)
    assert np.array_equal(again.quaternions_xyzw, vision.path.quaternions_xyzw)
    seen = {error.goal: error for error in vision.goal_errors}["truth"]
    ideal = {error.goal: error for error in exact.goal_errors}["truth"]
    assert seen.position_error_m <= min(ideal.position_error_m + 1.14e-3, 0.005), seen
    assert seen.orientation_error_deg <= min(ideal.orientation_error_deg + 1.2, 3.0), seen
    assert not vision.events, vision.events
    vision.save(tmp_path / "replay.json")
    assert ReplayResult.load(tmp_path / "replay.json").feedback_sensing == "vision"
    record = json.loads((tmp_path / "replay.json").read_text())
    del record["feedback_sensing"]  # a file written before the sensing was recorded
    (tmp_path / "replay.json").write_text(json.dumps(record))
    assert ReplayResult.load(tmp_path / "replay.json").feedback_sensing == "exact"
