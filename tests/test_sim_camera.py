"""The renderer's pixel convention, measured: a small sphere's blob against its projection."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from workbench.simulation.camera import Camera, pixels_from_points, render
from workbench.simulation.recipe import LightingSpec

LIGHTING = LightingSpec((0.4, -0.3, 1.0), 0.6, 0.45, 0.1, shadow=False)
CAMERA = Camera("cam", (1.0, -0.7, 0.9), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 40.0, 640, 416)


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
