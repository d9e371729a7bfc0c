"""The gripper the demonstrator's hand stands for: exact on the simulated hand's true marker
positions, and within the issue's figures on the reconstructed ones."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from workbench.grading.truth import gripper_errors, load_demo_truth, load_true_gripper
from workbench.model import MarkerPath
from workbench.robotics.hand import HandGeometry, gripper_from_hand, gripper_path
from workbench.scene import load_scene
from workbench.simulation.cell import FINGER_RADIUS_M
from workbench.simulation.paths import ObjectPath, hand_path, object_path
from workbench.simulation.recipe import Step
from workbench.trajectory.gaps import filled_positions

SAMPLES = Path(__file__).parents[1] / "sample_data"
DEMOS = [("push_pick_push", "demo"), ("regrasp", "demo"), ("dual", "demo"), ("bundle", "demo1")]


def _geometry(scene: str) -> HandGeometry:
    """The hand geometry of a shipped scene's scene.toml."""
    return load_scene(SAMPLES / scene).hand.geometry


@pytest.mark.parametrize(("scene", "demo"), DEMOS)
def test_true_marker_positions_give_the_true_gripper(scene: str, demo: str) -> None:
    truth = load_demo_truth(SAMPLES / scene, demo)
    wrist, thumb, index = (
        truth.markers_m[:, truth.marker_names.index(name)] for name in ("wrist", "thumb", "index")
    )
    geometry = _geometry(scene)
    tool, approach, closing, opening = gripper_from_hand(wrist, thumb, index, geometry)
    true = load_true_gripper(SAMPLES / scene, demo)
    frames = true.frames
    assert np.allclose(tool[frames], true.tool_m, atol=1e-6)
    assert np.allclose(approach[frames], true.approach, atol=1e-5)
    assert np.allclose(closing[frames], true.closing, atol=1e-5)
    assert np.allclose(opening[frames], true.opening_m, atol=1e-6)


@pytest.mark.parametrize(("scene", "demo"), [("push_pick_push", "demo"), ("bundle", "demo2")])
def test_reconstructed_hand_gives_the_gripper_within_the_figures(
    reconstructed, scene: str, demo: str
) -> None:
    _, run = reconstructed(scene)
    markers = MarkerPath.load(run.demo_path(demo, "markers.csv"))
    found = gripper_path(markers, _geometry(scene))
    true = load_true_gripper(SAMPLES / scene, demo)
    seen = found.valid[true.frames]
    assert seen.sum() >= 24  # frames where all three hand markers are reconstructed: 36, 118
    errors = gripper_errors(found, true.frames[seen], true, seen)
    assert errors["tool_rms_mm"] <= 2.3  # 0.74 and 1.52 mm
    assert errors["approach_rms_deg"] <= 0.55  # 0.36 and 0.22 deg
    assert errors["opening_rms_mm"] <= 0.7  # 0.47 and 0.41 mm


def test_short_gaps_are_bridged_and_long_ones_left_open() -> None:
    positions = np.column_stack([np.arange(20.0), np.zeros(20), np.zeros(20)])
    known = np.ones(20, bool)
    known[3:6] = False  # 3 frames
    known[10:17] = False  # 7 frames
    for bridge in ("linear", "minimum-jerk"):
        filled = filled_positions(positions, known, max_gap_frames=5, bridge=bridge)
        assert np.allclose(filled[3:6], positions[3:6])
        assert np.all(np.isnan(filled[10:17]))


def test_a_recording_without_hand_markers_is_refused() -> None:
    markers = MarkerPath(["red"], [0], np.zeros((1, 1, 3)), np.zeros((1, 1)), np.ones((1, 1), bool),
                         np.zeros((1, 1)), np.zeros((1, 1), bool))  # fmt: skip
    with pytest.raises(ValueError, match=r"no hand markers \['wrist', 'thumb', 'index'\]"):
        gripper_path(markers, HandGeometry())


def _carry_with_hand(opening_m: float) -> tuple[ObjectPath, np.ndarray]:
    """A rest, a carry pinched along y and a rest, and the hand's fingertip gaps."""
    steps = (
        Step("rest", frames=20),
        Step("carry", duration_s=2.0, to_xy_m=(0.5, 0.1), grasp_axis=1, grasp_height_m=0.02),
        Step("rest", frames=20),
    )
    path = object_path(steps, (0.4, 0.0), 0.0, (0.05, 0.06, 0.08), 0.625, 15.0)
    return path, hand_path(path, 15.0, opening_m)[1]


def test_the_simulated_hand_opens_to_reach_and_closes_on_the_carton() -> None:
    path, gaps = _carry_with_hand(0.03)
    carry = path.motions[0]
    pinch = 0.06 + 2 * FINGER_RADIUS_M
    assert np.allclose(gaps[carry.start : carry.stop + 1], pinch)
    assert np.isclose(gaps[0], pinch + 0.03) and np.isclose(gaps[-1], pinch + 0.03)
    closing = gaps[: carry.start]
    assert np.all(np.diff(closing) <= 1e-12)  # it only closes on the way down
    assert closing[-1] < pinch + 0.002 and closing[-6] > pinch + 0.01  # in its last third
    _, closed = _carry_with_hand(0.0)
    assert np.allclose(closed, pinch)  # without an opening it reaches with the grip's gap
