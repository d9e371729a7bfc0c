"""The renderer's pixel convention, measured: a small sphere's blob against its projection;
the simulated lens, exposure and sensor effects against what they should do to a frame."""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as p
import pytest

from workbench.simulation.camera import (
    Camera,
    distort,
    expose,
    pixels_from_points,
    render,
    sensor_gain,
)
from workbench.simulation.recipe import LightingSpec, SensorSpec
from workbench.simulation.record import BLUR_SAMPLES, exposure_times

LIGHTING = LightingSpec((0.4, -0.3, 1.0), 0.6, 0.45, 0.1, shadow=False)
CAMERA = Camera("cam", (1.0, -0.7, 0.9), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 40.0, 640, 416)
BARREL = dataclasses.replace(CAMERA, distortion=(-0.3, 0.05, 0.002, -0.001, 0.0))


@pytest.fixture(scope="module")
def client():
    """A PyBullet client holding one small sphere."""
    client = p.connect(p.DIRECT)
    visual = p.createVisualShape(p.GEOM_SPHERE, radius=0.015, physicsClientId=client)
    p.createMultiBody(0, -1, visual, physicsClientId=client)
    yield client
    p.disconnect(client)


def _place(client: int, centre) -> None:
    p.resetBasePositionAndOrientation(0, list(centre), [0, 0, 0, 1], physicsClientId=client)


def _centroid(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    return np.array([cols.mean(), rows.mean()])


@pytest.fixture(scope="module")
def blob_offsets_px() -> np.ndarray:
    """Segmentation-blob centroid minus projected centre (convention, naive) for 24 spheres."""
    client = p.connect(p.DIRECT)
    try:
        visual = p.createVisualShape(p.GEOM_SPHERE, radius=0.015, physicsClientId=client)
        sphere = p.createMultiBody(0, -1, visual, physicsClientId=client)
        rng = np.random.default_rng(3)
        offsets = []
        for centre in rng.uniform(-0.25, 0.25, (24, 3)):
            p.resetBasePositionAndOrientation(
                sphere, centre.tolist(), [0, 0, 0, 1], physicsClientId=client
            )
            _, segmentation = render(CAMERA, LIGHTING, client)
            rows, cols = np.nonzero(segmentation == sphere)
            blob = np.array([cols.mean(), rows.mean()])
            offsets.append(
                [
                    blob - pixels_from_points(CAMERA.P_world(), centre)[0],
                    blob - pixels_from_points(CAMERA.P_world(naive=True), centre)[0],
                ]
            )
        return np.array(offsets)
    finally:
        p.disconnect(client)


def test_blob_centroid_matches_projection(blob_offsets_px: np.ndarray) -> None:
    errors = np.linalg.norm(blob_offsets_px[:, 0], axis=1)
    assert np.median(errors) <= 0.15
    assert np.abs(blob_offsets_px[:, 0].mean(axis=0)).max() <= 0.1


def test_naive_projection_is_one_pixel_low(blob_offsets_px: np.ndarray) -> None:
    mean_offset = blob_offsets_px[:, 1].mean(axis=0)
    assert abs(mean_offset[0]) <= 0.1
    assert mean_offset[1] == pytest.approx(-1.0, abs=0.15)


def test_projection_matrix_is_normalised_depth() -> None:
    P = CAMERA.P_world()
    eye = np.array(CAMERA.eye_m)
    target = np.array(CAMERA.target_m)
    assert P[2] @ np.r_[target, 1] == pytest.approx(np.linalg.norm(target - eye))
    assert pixels_from_points(P, target)[0] == pytest.approx([320.0, 207.0])


def test_distorted_frames_put_the_sphere_where_the_lens_model_does(client: int) -> None:
    """Wide render remapped through the lens: blob centroids on the true lens projection,
    tens of pixels away from the pinhole projection towards the corners."""
    wide = BARREL.wide()
    assert wide.width_px > BARREL.width_px and wide.height_px > BARREL.height_px
    assert wide.focal_px() == pytest.approx(BARREL.focal_px())
    errors, pinhole_errors = [], []
    lens = BARREL.lens_camera()
    u, v = np.meshgrid(np.linspace(30, 610, 5), np.linspace(30, 386, 4))
    rays = lens.undistorted_rays(np.c_[u.ravel(), v.ravel()])
    in_camera = 1.3 * np.c_[rays, np.ones(len(rays))]
    for centre in (in_camera - lens.translation_m) @ lens.rotation:
        _place(client, centre)
        _, segmentation = render(wide, LIGHTING, client)
        mask = distort(segmentation.astype(np.float32), BARREL, nearest=True) == 0
        if mask.sum() < 20:
            continue
        blob = _centroid(mask)
        errors.append(np.linalg.norm(blob - BARREL.pixels_from_points(centre)[0]))
        pinhole_errors.append(
            np.linalg.norm(blob - pixels_from_points(BARREL.P_world(), centre)[0])
        )
    assert len(errors) == 20
    assert np.median(errors) <= 0.2 and max(errors) <= 0.45
    assert max(pinhole_errors) >= 10.0


def test_lens_camera_matches_the_pinhole_matrix() -> None:
    points = np.random.default_rng(5).uniform(-0.3, 0.3, (10, 3))
    pinhole = pixels_from_points(CAMERA.P_world(), points)
    assert CAMERA.lens_camera().pixels_from_points(points) == pytest.approx(pinhole, abs=1e-4)


def test_motion_blur_smears_a_moving_sphere_along_its_path(client: int) -> None:
    """Over half a frame's exposure a sphere moving 4 cm per frame leaves a streak ~2 cm long;
    the instant exposure leaves a round blob."""
    blurred = dataclasses.replace(CAMERA, sensor=SensorSpec(exposure_frames=0.5))
    times = exposure_times(blurred, 3)
    assert len(times) == BLUR_SAMPLES and times[-1] == 3.0
    assert min(times) == pytest.approx(2.75) and max(times) == pytest.approx(3.25)
    widths = []
    for camera in (CAMERA, blurred):
        frames = []
        for time in exposure_times(camera, 3):
            _place(client, (0.04 * (time - 3), 0.0, 0.0))
            frames.append(render(camera, LIGHTING, client)[0])
        image = expose(frames, camera, 0.0, 0.0, np.random.default_rng(0))
        dark = image.astype(float).sum(axis=2) < 0.9 * 3 * 255
        widths.append(np.ptp(np.nonzero(dark.any(axis=0))[0]))
    motion_px = np.ptp(pixels_from_points(CAMERA.P_world(), [[-0.01, 0, 0], [0.01, 0, 0]])[:, 0])
    assert widths[1] - widths[0] == pytest.approx(motion_px, abs=3)


def test_sensor_gain_is_gradient_flicker_and_white_balance() -> None:
    sensor = SensorSpec(
        white_balance=(1.2, 1.0, 0.8), light_gradient=(0.3, -0.1), light_flicker=(0.2, 2.0)
    )
    gain = sensor_gain(dataclasses.replace(CAMERA, sensor=sensor), 0.5)  # a quarter period
    assert gain.shape == (416, 640, 3)
    assert gain[208, 0, 1] == pytest.approx(0.7 * 1.2, abs=0.01)
    assert gain[208, -1, 1] == pytest.approx(1.3 * 1.2, abs=0.01)
    assert gain[-1, 320, 1] == pytest.approx(0.9 * 1.2, abs=0.01)
    assert gain[0, 0] / gain[0, 0, 1] == pytest.approx([1.2, 1.0, 0.8])
    assert sensor_gain(CAMERA, 0.5) is None


def test_expose_applies_gain_then_noise_of_the_cameras_sigma() -> None:
    grey = np.full((416, 640, 3), 100, np.uint8)
    camera = dataclasses.replace(CAMERA, sensor=SensorSpec(white_balance=(1.5, 1.0, 0.5)))
    image = expose([grey], camera, 0.0, 4.0, np.random.default_rng(1)).astype(float)
    assert image.mean(axis=(0, 1)) == pytest.approx([150, 100, 50], abs=0.1)
    assert image[:, :, 1].std() == pytest.approx(4.0, abs=0.1)
    plain = expose([grey], CAMERA, 0.0, 0.0, np.random.default_rng(1))
    assert plain is grey
