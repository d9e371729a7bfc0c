"""The segmenters `hough-plane` and `velocity-breaks`: the contract every segmenter keeps, the
acceptance floors on synthetic and shipped paths, and the degenerate cases."""

from __future__ import annotations

import tomllib
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from paths_synthetic import FPS, SIZE_M, demo_path, grade, minimum_jerk, noisy
from scipy.spatial.transform import Rotation

import workbench_plugins.segmentation as segmentation_plugin
from workbench.framework.plugins import PluginManager
from workbench.grading.truth import load_demo_truth
from workbench.io import read_json
from workbench.model import (
    SEGMENT_KINDS,
    PosePath,
    Segmentation,
    Segmentations,
)

NAMES = ("hough-plane", "velocity-breaks")
SAMPLE_DATA = Path(__file__).parents[1] / "sample_data"
SHIPPED = sorted(
    path
    for path in SAMPLE_DATA.glob("*/truth/*/poses.csv")
    if not path.parents[2].name.startswith(".")  # a scene still being written
)


@pytest.fixture(scope="module")
def manager() -> PluginManager:
    """A plugin manager with the segmentation plugin registered as its entry point does."""
    manager = PluginManager()
    manager.register(segmentation_plugin, "segmentation", "teach-workbench", "0")
    return manager


def segment(
    manager: PluginManager, name: str, poses: PosePath, size_m=SIZE_M, **given
) -> Segmentation:
    """Segment `poses` with the named segmenter, the carton's size and `given` parameters."""
    segmentation = manager.get("segmenter", name).create(given).segment(poses, size_m)
    check_contract(segmentation, poses)
    return segmentation


def check_contract(segmentation: Segmentation, poses: PosePath) -> None:
    """Ordered segments cover every frame once; planes are unit [n, d] on constrained only."""
    segments = segmentation.segments
    assert segments[0].start == poses.frames[0] and segments[-1].end == poses.frames[-1]
    for before, after in pairwise(segments):
        assert after.start == before.end + 1
    for segment in segments:
        assert segment.kind in SEGMENT_KINDS and segment.start <= segment.end
        assert (segment.plane is not None) == (segment.kind == "constrained")
        if segment.plane is not None:
            assert np.linalg.norm(segment.plane[:3]) == pytest.approx(1.0)
            assert 0.0 <= segment.residual_m < 0.003
    assert segmentation.support_planes.shape[1] == 4
    np.testing.assert_allclose(np.linalg.norm(segmentation.support_planes[:, :3], axis=1), 1.0)


def test_workbench_segmenters_registers_both_with_documented_parameters(
    manager: PluginManager,
) -> None:
    available = manager.implementations("segmenter")
    assert list(available) == list(NAMES)
    assert manager.get("segmenter").name == "hough-plane"
    for implementation in available.values():
        for parameter in implementation.parameters:
            assert parameter.description
            assert parameter.unit or parameter.name in ("noise_factor", "max_planes")
    assert "break_speed_m_per_s" in [p.name for p in available["velocity-breaks"].parameters]


SYNTHETIC_CASES = pytest.mark.parametrize(
    ("name", "tilt_deg", "regrasp"),
    [(name, *path) for name in NAMES for path in [(0.0, False), (20.0, False), (0.0, True)]],
)
"""Every segmenter on the synthetic paths: flat, tilted 20 degrees, and with a regrasp."""


@SYNTHETIC_CASES
def test_exact_paths_meet_the_floors(
    manager: PluginManager, name: str, tilt_deg: float, regrasp: bool
) -> None:
    demo = demo_path(tilt_deg, regrasp)
    found = segment(manager, name, demo.poses)
    result = grade(found, demo.labels, demo.table_plane)
    assert result.meets_floors(), result
    assert len(found.segments) == 7
    np.testing.assert_allclose(found.support_planes[0], demo.table_plane, atol=1e-3)


def check_floors_under_noise(
    manager: PluginManager,
    name: str,
    poses: PosePath,
    labels: list[str],
    table: np.ndarray,
    size_m=SIZE_M,
) -> None:
    """With 1 mm and 0.5 degrees of Gaussian noise on every axis and 5 frames lost, over 5
    noise draws: every true segment matched once within 3 frames, the planes within 1 degree
    and 2 mm, and 97% of the frames labelled right on average (95% in every draw: an
    unlucky draw puts a gentle boundary a frame or two off)."""
    accuracies = []
    for seed in range(5):
        found = segment(manager, name, noisy(poses, 0.001, 0.5, seed=seed, drop=5), size_m)
        result = grade(found, labels, table)
        assert not result.unmatched and result.boundary_error_frames <= 3, result
        assert result.normal_error_deg <= 1.0 and result.offset_error_m <= 0.002, result
        assert result.accuracy >= 0.95, result
        accuracies.append(result.accuracy)
    assert np.mean(accuracies) >= 0.97, accuracies


@SYNTHETIC_CASES
def test_noisy_paths_meet_the_floors(
    manager: PluginManager, name: str, tilt_deg: float, regrasp: bool
) -> None:
    demo = demo_path(tilt_deg, regrasp)
    check_floors_under_noise(manager, name, demo.poses, demo.labels, demo.table_plane)


def _truth(poses_csv: Path) -> tuple[PosePath, list[str], np.ndarray, dict]:
    """Poses, labels, table plane (reference frame) and box size of a shipped demo."""
    scene = poses_csv.parents[2]
    truth = load_demo_truth(scene, poses_csv.parent.name)
    table = np.array(read_json(scene / "truth" / "scene.json")["table_plane_ref"])
    size = tomllib.loads((scene / "scene.toml").read_text())["object"]["size"]
    return truth.poses, truth.labels, table, size


@pytest.mark.parametrize("noisy", [False, True], ids=["true", "noisy"])
@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("poses_csv", SHIPPED, ids=lambda p: f"{p.parents[2].name}-{p.parent.name}")
def test_shipped_poses_meet_the_floors(
    manager: PluginManager, name: str, poses_csv: Path, noisy: bool
) -> None:
    """The true poses, and the true poses with noise added, meet the floors."""
    poses, labels, table, size = _truth(poses_csv)
    if noisy:
        check_floors_under_noise(manager, name, poses, labels, table, size)
    else:
        result = grade(segment(manager, name, poses, size), labels, table)
        assert result.meets_floors(), result


def _path(positions_m: np.ndarray, rotations: Rotation) -> PosePath:
    n = len(positions_m)
    return PosePath(np.arange(n), np.arange(n) / FPS, positions_m, rotations.as_quat(), [True] * n)


def _straight_slide(tilt: Rotation) -> tuple[PosePath, np.ndarray]:
    """Rest, a straight 0.2 m slide without turning, rest, on a table tilted by `tilt`:
    the centres lie on a line, which lies on many planes."""
    s = minimum_jerk(np.arange(1, 31) / 30)
    table_m = np.r_[np.zeros(15), s, np.ones(15)][:, None] * [0.2, 0.0, 0.0] + [0.3, 0.1, 0.04]
    n = len(table_m)
    poses = _path(tilt.apply(table_m), tilt * Rotation.from_quat(np.tile([0, 0, 0, 1.0], (n, 1))))
    normal = tilt.apply([0.0, 0.0, 1.0])
    return poses, np.r_[normal, 0.0]


@pytest.mark.parametrize("name", NAMES)
def test_a_straight_slide_takes_its_plane_from_the_face_it_slides_on(
    manager: PluginManager, name: str
) -> None:
    tilt = Rotation.from_euler("xy", [10.0, -25.0], degrees=True)
    poses, table = _straight_slide(tilt)
    found = segment(manager, name, noisy(poses, 0.0005, 0.25, seed=3))
    assert [s.kind for s in found.segments] == ["rest", "constrained", "rest"]
    plane = found.segments[1].plane
    assert np.degrees(np.arccos(plane[:3] @ table[:3])) < 0.5
    assert abs(plane[3] - table[3]) < 0.002


@pytest.mark.parametrize("name", NAMES)
def test_noise_level_jitter_is_rest(manager: PluginManager, name: str) -> None:
    still = _path(np.tile([0.4, 0.0, 0.04], (90, 1)), Rotation.identity(90))
    found = segment(manager, name, noisy(still, 0.001, 0.5, seed=5, drop=3))
    assert [(s.kind, s.start, s.end) for s in found.segments] == [("rest", 0, 89)]
    np.testing.assert_allclose(found.support_planes, [[0.0, 0.0, 1.0, 0.0]], atol=2e-3)


@pytest.mark.parametrize("name", NAMES)
def test_without_the_box_size_the_plane_is_that_of_the_centres(
    manager: PluginManager, name: str
) -> None:
    demo = demo_path()
    found = manager.get("segmenter", name).create().segment(demo.poses, (0.0, 0.0, 0.0))
    planes = [s.plane for s in found.segments if s.kind == "constrained"]
    assert len(planes) == 2
    np.testing.assert_allclose(
        planes, [demo.table_plane - np.r_[0, 0, 0, SIZE_M[2] / 2]] * 2, atol=1e-3
    )


@pytest.mark.parametrize("name", NAMES)
def test_invalid_frames_are_bridged_and_a_path_without_poses_is_refused(
    manager: PluginManager, name: str
) -> None:
    demo = demo_path()
    poses = noisy(demo.poses, 0.0, 0.0, drop=15)
    assert grade(segment(manager, name, poses), demo.labels, demo.table_plane).accuracy > 0.95
    lost = noisy(demo.poses, 0.0, 0.0, drop=len(demo.labels))
    with pytest.raises(ValueError, match="no valid pose"):
        manager.get("segmenter", name).create().segment(lost, SIZE_M)
    single = _path(np.array([[0.4, 0.0, 0.04]]), Rotation.identity(1))
    assert [s.kind for s in segment(manager, name, single).segments] == ["rest"]


def _lift_off_while_sliding() -> tuple[PosePath, int]:
    """A 0.25 m slide along x whose last 30 of 75 frames lift the carton without a pause, carry
    it 0.15 m along y and set it down; the first frame off the table."""
    x = 0.3 + 0.25 * minimum_jerk(np.arange(1, 76) / 75)
    carry = minimum_jerk(np.arange(-44, 31) / 30)
    moving = np.c_[x, 0.15 * carry, 0.04 + 0.1 * np.sin(np.pi * carry)]
    still = np.tile([0.3, 0.0, 0.04], (15, 1))
    positions = np.vstack([still, moving, np.tile(moving[-1], (15, 1))])
    return _path(positions, Rotation.identity(len(positions))), 15 + 45


def test_hough_plane_cuts_a_slide_where_the_carton_leaves_the_table(
    manager: PluginManager,
) -> None:
    """The cut comes when the lowest point is `plane_residual_m` (3 mm) up: 4 frames late."""
    poses, lift_off = _lift_off_while_sliding()
    found = segment(manager, "hough-plane", poses)
    assert [s.kind for s in found.segments] == ["rest", "constrained", "unconstrained", "rest"]
    assert 0 <= found.segments[2].start - lift_off <= 5


def test_velocity_breaks_needs_a_speed_minimum_to_cut(manager: PluginManager) -> None:
    """Without one, slide and lift form one primitive, which is not on a plane."""
    poses, _ = _lift_off_while_sliding()
    found = segment(manager, "velocity-breaks", poses)
    assert "constrained" not in [s.kind for s in found.segments]  # nothing slid on a wall


def _slide_that_turns() -> tuple[PosePath, int]:
    """A slide along x that, while slowing, turns into a slide along y; the slowest frame."""
    x = 0.3 + 0.15 * minimum_jerk(np.arange(1, 76) / 45)
    y = 0.12 * minimum_jerk(np.arange(-37, 38) / 38)
    positions = np.vstack([np.tile([0.3, 0.0, 0.04], (15, 1)), np.c_[x, y, np.full(75, 0.04)]])
    positions = np.vstack([positions, np.tile(positions[-1], (15, 1))])
    speed = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    middle = slice(40, 80)
    return _path(positions, Rotation.identity(len(positions))), 41 + int(np.argmin(speed[middle]))


def test_velocity_breaks_cuts_at_the_speed_minimum(manager: PluginManager) -> None:
    poses, slowest = _slide_that_turns()
    found = segment(manager, "velocity-breaks", poses)
    assert [s.kind for s in found.segments] == ["rest", "constrained", "constrained", "rest"]
    assert abs(found.segments[2].start - slowest) <= 2
    assert [s.kind for s in segment(manager, "hough-plane", poses).segments] == [
        "rest",
        "constrained",
        "rest",
    ]


@pytest.mark.parametrize("name", NAMES)
def test_segments_round_trip_through_segments_json(
    manager: PluginManager, name: str, tmp_path: Path
) -> None:
    demo = demo_path()
    found = segment(manager, name, demo.poses)
    Segmentations({"demo": found}).save(tmp_path / "segments.json")
    loaded = Segmentations.load(tmp_path / "segments.json")["demo"]
    assert [(s.kind, s.start, s.end) for s in loaded.segments] == [
        (s.kind, s.start, s.end) for s in found.segments
    ]
    np.testing.assert_allclose(loaded.support_planes, found.support_planes)


@settings(max_examples=25, deadline=None)
@given(
    name=st.sampled_from(NAMES),
    lost=st.lists(st.booleans(), min_size=1, max_size=60),
    first_frame=st.integers(0, 500),
    seed=st.integers(0, 1000),
)
def test_any_path_is_covered_in_order(name: str, lost: list, first_frame: int, seed: int) -> None:
    """Random walks with random lost frames (not all): the contract holds."""
    rng = np.random.default_rng(seed)
    n = len(lost)
    valid = ~np.array(lost)
    valid[rng.integers(n)] = True
    positions = np.cumsum(rng.normal(0.0, 0.01, (n, 3)), axis=0)
    positions[~valid] = np.nan
    quaternions = Rotation.random(n, random_state=seed).as_quat()
    frames = first_frame + np.arange(n)
    poses = PosePath(frames, frames / FPS, positions, quaternions, valid)
    manager = PluginManager()
    manager.register(segmentation_plugin, "segmentation", "teach-workbench", "0")
    segment(manager, name, poses)


@pytest.mark.parametrize("name", NAMES)
def test_jumps_that_come_straight_back_are_outliers(manager: PluginManager, name: str) -> None:
    """Four valid poses off by 2 cm and 10 degrees (a tracking glitch) change nothing."""
    demo = demo_path()
    poses = noisy(demo.poses, 0.001, 0.5, seed=1)
    glitches = [8, 60, 120, 165]
    poses.positions_m[glitches] += [0.02, -0.01, 0.01]
    poses.quaternions_xyzw[glitches] = (
        Rotation.from_euler("x", 10.0, degrees=True)
        * Rotation.from_quat(poses.quaternions_xyzw[glitches])
    ).as_quat()
    result = grade(segment(manager, name, poses), demo.labels, demo.table_plane)
    assert result.meets_floors(), result


@pytest.mark.parametrize("name", NAMES)
def test_scattered_valid_frames_give_no_noise_estimate_but_a_segmentation(name: str) -> None:
    """Runs of 3 valid frames every 8: enough frame triples for a noise estimate, but no
    window mostly valid (a case found by the random test above)."""
    n = 8 * 40
    valid = np.arange(n) % 8 < 3
    positions = np.where(valid[:, None], np.linspace(0.0, 0.2, n)[:, None] * [1, 0, 0], np.nan)
    quaternions = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    frames = np.arange(n)
    poses = PosePath(frames, frames / FPS, positions, quaternions, valid)
    manager = PluginManager()
    manager.register(segmentation_plugin, "segmentation", "teach-workbench", "0")
    segment(manager, name, poses)


def _carry_turning_half_a_turn(size_m: np.ndarray) -> PosePath:
    """Rest, a carry along y (lift, slide, turn 180 deg about z, lower), rest: at both rests
    and along the lifted slide the box's -x face touches one wall, x = 0.4 - half its x."""
    lift = minimum_jerk(np.arange(1, 11) / 10)
    slide = minimum_jerk(np.arange(1, 21) / 20)
    z = np.r_[np.zeros(30), lift, np.ones(30), lift[::-1], np.zeros(30)] * 0.08
    y = np.r_[np.zeros(40), slide, np.ones(50)] * 0.1
    yaw = np.r_[np.zeros(60), minimum_jerk(np.arange(1, 11) / 10), np.ones(40)] * 180.0
    positions = np.column_stack([np.full(len(z), 0.4), y, z + size_m[2] / 2])
    return _path(positions, Rotation.from_euler("z", yaw[:, None], degrees=True))


@pytest.mark.parametrize("name", NAMES)
def test_a_wall_that_two_rests_touch_is_no_support(manager: PluginManager, name: str) -> None:
    """A tall box carried half a turn rests twice against the same vertical plane, which also
    holds the lifted slide; only the table, sloping less than a box can rest on, supports it."""
    size_m = np.array([0.04, 0.044, 0.093])
    poses = noisy(_carry_turning_half_a_turn(size_m), 0.0003, 0.2, seed=2)
    found = segment(manager, name, poses, size_m)
    np.testing.assert_allclose(found.support_planes, [[0.0, 0.0, 1.0, 0.0]], atol=3e-3)
    assert "constrained" not in [s.kind for s in found.segments]  # nothing slid on a wall
