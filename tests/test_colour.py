"""A camera's white balance fitted from its frames' blobs, and the tracker through a colour
cast and uneven light."""

from __future__ import annotations

import numpy as np
import pytest
from test_tracker import FRAMES, MARKERS, marker_paths, render

from workbench.scene import MarkerSpec
from workbench.vision.blobs import ColourMatch, hsv_from_rgb
from workbench.vision.colour import WhiteBalance, white_balance_of_frames
from workbench_plugins.kalman_blob import KalmanBlobTracker

HAND = [
    MarkerSpec("wrist", (250, 140, 20)),
    MarkerSpec("thumb", (20, 220, 220)),
    MarkerSpec("index", (150, 50, 230)),
]
UNLISTED = (255, 0, 255)  # a colour in view that the scene does not list (a robot's marker)


def seen_through(frames: list[np.ndarray], gains: tuple[float, float, float]) -> list[np.ndarray]:
    """The frames through a camera with `gains` and light falling off by 30 % from the left
    edge to the right and flickering by 10 % from frame to frame."""
    width = frames[0].shape[1]
    ramp = np.linspace(1.0, 0.7, width)[None, :, None]
    return [
        np.clip(frame * ramp * (1.0 + 0.1 * np.sin(index)) * np.array(gains), 0, 255).astype(
            np.uint8
        )
        for index, frame in enumerate(frames)
    ]


def scene_frames() -> tuple[list[np.ndarray], list[MarkerSpec]]:
    """Frames of the object's three markers and the hand's three, and an unlisted colour's
    blob, and the six listed markers."""
    markers = MARKERS + HAND
    paths = marker_paths()
    paths = np.concatenate([paths, paths[:, :, ::-1] * [1.1, 0.5] + [0.0, 10.0]])
    frames = render(paths, markers=markers, occluded=(0, range(0)))
    for frame in frames:
        frame[10:20, 150:160] = UNLISTED
    return frames, markers


@pytest.mark.parametrize("gains", [(1.15, 1.0, 0.8), (0.85, 1.0, 1.2), (1.0, 1.0, 1.0)])
def test_the_white_balance_is_recovered_from_the_markers_blobs(gains) -> None:
    frames, markers = scene_frames()
    fitted = white_balance_of_frames(
        seen_through(frames[:10], gains), [m.color_rgb for m in markers], 4
    )
    assert np.allclose(fitted.gains, gains, rtol=0.03)


def test_a_frame_without_saturated_blobs_is_neutral() -> None:
    grey = np.full((40, 60, 3), 128, np.uint8)
    assert white_balance_of_frames([grey], [m.color_rgb for m in MARKERS], 4).is_neutral


def test_the_correction_undoes_the_gains() -> None:
    """Within a level, where the cast does not clip a channel."""
    colours = np.round(0.8 * np.array([[m.color_rgb for m in MARKERS + HAND]])).astype(np.uint8)
    balance = WhiteBalance((0.85, 1.0, 1.2))
    cast = np.clip(np.round(colours * np.array(balance.gains)), 0, 255).astype(np.uint8)
    assert np.abs(balance.corrected(cast).astype(int) - colours).max() <= 1


def test_the_tracker_keeps_every_marker_through_a_cast_and_uneven_light() -> None:
    """Under a cast of the strength the fixed hue tolerances miss the index marker, the
    tracker fits the camera's white balance from the first frames and tracks every marker
    within a fraction of a pixel, each on its own path."""
    frames, markers = scene_frames()
    cast = seen_through(frames, (0.75, 1.0, 1.3))
    index = ColourMatch.from_rgb(HAND[2].color_rgb)
    recorded = np.clip(np.array([[HAND[2].color_rgb]]) * [0.75, 1.0, 1.3], 0, 255)
    assert not index.mask(hsv_from_rgb(recorded.astype(np.uint8)))[0, 0]
    paths = np.concatenate([marker_paths(), marker_paths()[:, :, ::-1] * [1.1, 0.5] + [0, 10]])
    pixels, visible, _ = KalmanBlobTracker().track_video(cast, markers, FRAMES)
    errors = np.linalg.norm(pixels - paths, axis=-1)
    assert visible.all()
    assert np.median(errors) < 0.3 and errors.max() < 1.0


def test_gains_within_the_neutral_tolerance_are_taken_as_one() -> None:
    frames, markers = scene_frames()
    cast = seen_through(frames[:10], (1.04, 1.0, 0.96))
    colours = [m.color_rgb for m in markers]
    assert not white_balance_of_frames(cast, colours, 4).is_neutral
    assert white_balance_of_frames(cast, colours, 4, neutral_tolerance=0.08).is_neutral
