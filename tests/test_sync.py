"""Unsynchronised cameras: start offsets from timestamps and from the calibration motion, and
the reconstruction pairing pixels at common instants."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from synthetic import OBJECT, true_dlts

from workbench.grading.truth import load_demo_truth
from workbench.io import read_json
from workbench.model import Calibration, CameraCalibration, PixelTracks, RobotCalibration
from workbench.model.calibration import CalibrationQuality
from workbench.scene import load_scene
from workbench.vision import dlt
from workbench.vision.blobs import ColourMatch
from workbench.vision.lens import LensCamera, camera_from_dict
from workbench.vision.sync import (
    offsets_from_extras,
    offsets_from_times,
    offsets_from_tracks,
    offsets_of_recording,
    offsets_to_extras,
    tracks_at_instants,
)
from workbench_plugins.reconstruction import PARAMETERS, TriangulateKabsch, at_common_instants

REST_FRAMES, MOVE_FRAMES, POINTS = 5, 8, 27
CAMERAS = ("cam0", "cam1")
GRID = np.random.default_rng(0).uniform([0.3, -0.15, 0.05], [0.6, 0.15, 0.3], (POINTS, 3))


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def grid_motion(times: np.ndarray) -> np.ndarray:
    """The hand marker's path (m) at times (frames): a rest, then a minimum-jerk move to each
    grid point and a rest there."""
    period = REST_FRAMES + MOVE_FRAMES
    starts = np.vstack([GRID[:1], GRID[:-1]])
    index = np.clip((times // period).astype(int), 0, POINTS - 1)
    progress = np.clip((times - index * period - REST_FRAMES) / MOVE_FRAMES, 0, 1)
    progress = np.where(times >= POINTS * period, 1.0, progress)
    return starts[index] + minimum_jerk(progress)[:, None] * (GRID[index] - starts[index])


def filmed(offset_frames: float, sigma_px: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Two cameras' pixel tracks [2, F, 2] of the grid motion, the second started late."""
    count = POINTS * (REST_FRAMES + MOVE_FRAMES) + REST_FRAMES
    rng = np.random.default_rng(seed)
    tracks = [
        dlt.pixels_from_points(coefficients, grid_motion(np.arange(count) + offset))
        + rng.normal(0, sigma_px, (count, 2))
        for coefficients, offset in zip(true_dlts(), (0.0, offset_frames), strict=True)
    ]
    return np.stack(tracks), np.ones((2, count), bool)


@pytest.mark.parametrize("offset", [0.4, -0.25, 2.7, -1.6])
def test_the_offset_is_recovered_from_the_grid_motion(offset: float) -> None:
    pixels, visible = filmed(offset, 0.2, seed=1)
    found = offsets_from_tracks(["cam0", "cam1"], pixels, visible)
    assert found["cam0"].offset_frames == pytest.approx(0.0, abs=1e-9)
    assert found["cam1"].offset_frames == pytest.approx(offset, abs=0.06)
    assert found["cam1"].moves >= POINTS - 2


def test_hidden_frames_cost_moves_not_accuracy() -> None:
    pixels, visible = filmed(0.4, 0.2, seed=2)
    visible[1, 100:160] = False
    pixels[1, 100:160] = np.nan
    found = offsets_from_tracks(["cam0", "cam1"], pixels, visible)["cam1"]
    assert found.offset_frames == pytest.approx(0.4, abs=0.06)
    assert found.moves < POINTS - 3


def test_of_shifts_pairing_about_as_many_moves_the_nearest_zero_is_taken() -> None:
    """The first camera sees only some moves of the repeating grid motion, so that shifting
    the second camera's by two periods pairs one more of them than the true shift."""
    pixels, visible = filmed(0.4, 0.2, seed=4)
    visible[0, :60] = visible[0, 180:] = False
    pixels[0, ~visible[0]] = np.nan
    found = offsets_from_tracks(["cam0", "cam1"], pixels, visible)["cam1"]
    assert found.offset_frames == pytest.approx(0.4, abs=0.06)


def test_a_still_marker_gives_no_offset() -> None:
    still = np.full((2, 50, 2), 100.0) + np.random.default_rng(3).normal(0, 0.2, (2, 50, 2))
    assert offsets_from_tracks(["a", "b"], still, np.ones((2, 50), bool))["b"] is None


def test_offsets_from_timestamps_and_through_the_extras() -> None:
    frames = np.arange(20)
    times = {"cam0": frames / 15, "cam1": (frames + 0.4) / 15 + 1e-4 * np.sin(frames)}
    offsets = offsets_from_times(times, 15.0)
    assert offsets == pytest.approx({"cam0": 0.0, "cam1": 0.4}, abs=0.01)
    extras = offsets_to_extras(offsets)
    assert set(extras) == {"time_offset_frames.cam0", "time_offset_frames.cam1"}
    assert offsets_from_extras(extras, ["cam1", "cam2"]) == pytest.approx([0.4, 0.0], abs=0.01)


def test_tracks_at_instants_interpolate_and_drop_what_lies_outside() -> None:
    pixels = np.c_[np.arange(10.0), 2 * np.arange(10.0)]
    visible = np.ones(10, bool)
    visible[5] = False
    moved, seen = tracks_at_instants(pixels, visible, 0.4)
    assert moved[1:] == pytest.approx(pixels[1:] - [0.4, 0.8])
    assert not seen[0]  # before the recording's start
    assert seen.tolist() == [False, True, True, True, True, False, False, True, True, True]
    same, same_seen = tracks_at_instants(pixels, visible, 0.0)
    assert same is pixels and same_seen is visible


def object_tracks(offset_frames: float) -> tuple[PixelTracks, np.ndarray]:
    """The synthetic object turning and sliding, filmed by two cameras, the second started
    `offset_frames` late, and its true positions (m) at the first camera's frames."""
    count = 40
    layout = np.array([marker["position"] for marker in OBJECT["markers"]])

    def centres_at(times: np.ndarray) -> np.ndarray:
        return np.c_[0.35 + 0.012 * times, 0.05 * np.sin(times / 6), np.full(count, 0.1)]

    def markers_at(times: np.ndarray) -> np.ndarray:
        rotations = Rotation.from_euler("z", 5.0 * times[:, None], degrees=True)
        return np.stack([rotations.apply(point) + centres_at(times) for point in layout], axis=1)

    frames = np.arange(count, dtype=float)
    pixels = np.stack(
        [
            np.stack(
                [dlt.pixels_from_points(coefficients, points) for points in markers_at(times)]
            ).transpose(1, 0, 2)
            for coefficients, times in zip(
                true_dlts(), (frames, frames + offset_frames), strict=True
            )
        ]
    )
    names = [marker["name"] for marker in OBJECT["markers"]]
    visible = np.ones(pixels.shape[:3], bool)
    tracks = PixelTracks(["cam0", "cam1"], names, 15.0, pixels, visible, ~visible)
    return tracks, centres_at(frames)


def reconstruct(tracks: PixelTracks, extras: dict[str, float], sync: bool):
    calibration = Calibration(
        "left",
        {name: CameraCalibration(dlts) for name, dlts in zip(CAMERAS, true_dlts(), strict=True)},
        {"left": RobotCalibration(np.eye(4))},
        CalibrationQuality(extras=extras),
    )
    scene = SimpleNamespace(
        object=SimpleNamespace(
            markers=[
                SimpleNamespace(name=marker["name"], position_m=np.array(marker["position"]))
                for marker in OBJECT["markers"]
            ]
        )
    )
    settings = {parameter.name: parameter.default for parameter in PARAMETERS}
    settings.update(sync_cameras=sync, smoothing_frames=0)
    reconstructor = TriangulateKabsch(**settings)
    return reconstructor.reconstruct(tracks, calibration, scene, lambda *args: None)


def test_the_reconstruction_pairs_pixels_at_common_instants() -> None:
    """Half a frame late, the second camera's pixels triangulate with residuals of pixels;
    interpolated to the first camera's instants they meet again."""
    tracks, true_centres = object_tracks(0.5)
    extras = offsets_to_extras({"cam0": 0.0, "cam1": 0.5})
    paired, paired_poses = reconstruct(tracks, extras, sync=True)
    unpaired, unpaired_poses = reconstruct(tracks, extras, sync=False)
    inner = slice(1, -1)
    assert np.nanmedian(unpaired.residual_px[inner]) > 0.5
    assert np.nanmedian(paired.residual_px[inner]) < 0.5 * np.nanmedian(unpaired.residual_px[inner])
    assert not paired.valid[0].any()  # no pixel of the second camera before its start
    errors = np.linalg.norm(paired_poses.positions_m[inner] - true_centres[inner], axis=-1)
    unpaired_errors = np.linalg.norm(
        unpaired_poses.positions_m[inner] - true_centres[inner], axis=-1
    )
    assert np.sqrt(np.nanmean(errors**2)) < 0.5 * np.sqrt(np.nanmean(unpaired_errors**2))


def test_the_recordings_own_offsets_come_before_the_calibrations() -> None:
    """Tracks that carry their recording's start offsets (its capture times) are paired by
    them, whatever the calibration holds; they survive a save and a load."""
    late, true_centres = object_tracks(0.5)
    tracks = dataclasses.replace(late, start_offsets_frames=np.array([0.0, 0.5]))
    wrong = offsets_to_extras({"cam0": 0.0, "cam1": -0.5})
    _, own = reconstruct(tracks, wrong, sync=True)
    _, by_calibration = reconstruct(late, wrong, sync=True)
    inner = slice(2, -2)

    def rms(poses) -> float:
        errors = np.linalg.norm(poses.positions_m[inner] - true_centres[inner], axis=-1)
        return float(np.sqrt(np.nanmean(errors**2)))

    assert rms(own) < 0.5 * rms(by_calibration)


def test_tracks_keep_their_start_offsets_through_a_file(tmp_path: Path) -> None:
    late, _ = object_tracks(0.5)
    tracks = dataclasses.replace(late, start_offsets_frames=np.array([0.0, 0.5]))
    tracks.save(tmp_path / "tracks.npz")
    np.testing.assert_array_equal(
        PixelTracks.load(tmp_path / "tracks.npz").start_offsets_frames, [0.0, 0.5]
    )
    late.save(tmp_path / "plain.npz")
    assert PixelTracks.load(tmp_path / "plain.npz").start_offsets_frames is None


def test_offsets_under_the_tolerance_are_taken_as_none() -> None:
    tracks, _ = object_tracks(0.5)
    small = offsets_to_extras({"cam0": 0.02, "cam1": 0.07})
    assert at_common_instants(tracks, small, 0.1) is tracks
    moved = at_common_instants(tracks, small, 0.0)
    assert not np.allclose(moved.pixels_px[1, :, 1:-1], tracks.pixels_px[1, :, 1:-1])
    np.testing.assert_array_equal(moved.pixels_px[0], tracks.pixels_px[0])


WIDE_ANGLE = Path(__file__).parents[1] / "sample_data" / "wide_angle"


def test_the_wide_angle_scenes_start_offset_is_recovered_within_a_tenth_of_a_frame() -> None:
    scene = load_scene(WIDE_ANGLE)
    cameras = read_json(WIDE_ANGLE / "truth" / "cameras.json")["cameras"]
    colour = ColourMatch.from_rgb(scene.calibration_marker.color_rgb)
    found = offsets_of_recording(scene.calibrations["left"], colour, scene.fps)
    assert found["cam0"] == 0.0
    true = cameras["cam1"]["start_offset_frames"] - cameras["cam0"]["start_offset_frames"]
    assert true == 0.4
    assert found["cam1"] == pytest.approx(true, abs=0.1)


def test_the_wide_angle_truth_gives_the_distorting_lens() -> None:
    """truth/cameras.json's lens projects the true marker centres onto the true pixels of
    visibility.csv, tens of pixels from its pinhole part's projection at the corners."""
    lens = camera_from_dict(
        read_json(WIDE_ANGLE / "truth" / "cameras.json")["cameras"]["cam0"]["lens"]
    )
    assert lens.distortions[0] == -0.3
    T_world_from_ref = np.linalg.inv(
        np.array(read_json(WIDE_ANGLE / "truth" / "scene.json")["T_ref_from_world"])
    )
    truth = load_demo_truth(WIDE_ANGLE, "demo")
    points_ref = truth.markers_m.transpose(1, 0, 2).reshape(-1, 3)  # as pixels_px: [M, F]
    points = points_ref @ T_world_from_ref[:3, :3].T + T_world_from_ref[:3, 3]
    camera = truth.camera_names.index("cam0")
    true_px = truth.pixels_px[camera].reshape(-1, 2)
    shown = np.all(np.isfinite(true_px), axis=1) & np.all(np.isfinite(points), axis=1)
    apart = np.linalg.norm(lens.pixels_from_points(points[shown]) - true_px[shown], axis=1)
    assert apart.max() < 2e-3
    pinhole = LensCamera(lens.matrix, np.zeros(5), lens.size_px, lens.rotation, lens.translation_m)
    undistorted = pinhole.pixels_from_points(points[shown])
    assert np.linalg.norm(undistorted - true_px[shown], axis=1).max() > 10
