"""Rendering one recording: pose the cell frame by frame, film it with every camera."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from workbench.simulation.camera import (
    Camera,
    depths_from_points,
    expose,
    render,
)
from workbench.simulation.recipe import LightingSpec, VideoSpec
from workbench.simulation.video import FrameWriter, video_path

VISIBLE_FRACTION = 0.3
BLUR_SAMPLES = 5  # renders averaged over a camera's exposure


@dataclass(frozen=True)
class TrackedMarker:
    """A marker whose true pixel and visibility are recorded: its body and radius (m)."""

    name: str
    body: int
    radius_m: float


@dataclass(frozen=True)
class Visibility:
    """One marker seen by one camera in one frame: true pixel of its centre, the fraction of its
    unoccluded disc that shows, and whether that makes it visible."""

    frame: int
    camera: str
    marker: str
    u_px: float
    v_px: float
    visible: bool
    fraction: float


def record(
    client: int,
    cameras: list[Camera],
    lighting: LightingSpec,
    video: VideoSpec,
    n_frames: int,
    pose_at: Callable[[float], None],
    folder: Path,
    rng: np.random.Generator,
    markers: list[TrackedMarker],
    progress: Callable[[int], None],
) -> tuple[list[Visibility], np.ndarray]:
    """Film `n_frames` frames into `folder`; `pose_at(t)` sets up the scene at time t
    (frames, fractional between frames). Frame k of a camera is exposed around
    k + its start offset.

    Returns the visibility rows and the markers' world centres per frame (N, M, 3), m, at the
    frames' nominal times k.
    """
    writers = [
        FrameWriter(
            video_path(folder, c.name, video.codec),
            video.codec,
            video.fps,
            (c.width_px, c.height_px),
            video.quality,
            video.bitrate_kbps,
        )
        for c in cameras
    ]
    rows: list[Visibility] = []
    centres_per_frame = []
    try:
        for frame in range(n_frames):
            pose_at(frame)
            centres_per_frame.append(_centres(client, markers))
            posed = float(frame)
            for camera, writer in zip(cameras, writers, strict=True):
                sigma = camera.sensor.noise_sigma
                frames, segmentation, posed = _exposure(
                    client, camera, lighting, frame, pose_at, posed
                )
                capture_s = (frame + camera.sensor.start_offset_frames) / video.fps
                image = expose(
                    frames, camera, capture_s, video.noise_sigma if sigma is None else sigma, rng
                )
                writer.write(image)
                rows += _visibility(frame, camera, segmentation, markers, _centres(client, markers))
            progress(frame + 1)
    finally:
        for writer in writers:
            writer.close()
    return rows, np.array(centres_per_frame).reshape(n_frames, len(markers), 3)


def _centres(client: int, markers: list[TrackedMarker]) -> np.ndarray:
    """The markers' world centres (M, 3), m, as the scene is posed now."""
    return np.array(
        [p.getBasePositionAndOrientation(m.body, physicsClientId=client)[0] for m in markers]
    ).reshape(-1, 3)


def exposure_times(camera: Camera, frame: int) -> list[float]:
    """The instants (frames) a camera's frame is rendered at: its capture time k + offset,
    or BLUR_SAMPLES instants spread evenly over its exposure, the capture time last."""
    capture = frame + camera.sensor.start_offset_frames
    exposure = camera.sensor.exposure_frames
    if exposure <= 0:
        return [capture]
    spread = np.linspace(-exposure / 2, exposure / 2, BLUR_SAMPLES)
    return [float(capture + s) for s in spread if s != 0] + [capture]


def _exposure(
    client: int,
    camera: Camera,
    lighting: LightingSpec,
    frame: int,
    pose_at: Callable[[float], None],
    posed: float,
) -> tuple[list[np.ndarray], np.ndarray, float]:
    """Renders of the camera's wide (undistorted) view over its frame's exposure and its
    segmentation at the capture time; the scene is left posed at that time, returned."""
    wide = camera.wide()
    frames = []
    for time in exposure_times(camera, frame):
        if time != posed:
            pose_at(time)
            posed = time
        rgb, segmentation = render(wide, lighting, client)
        frames.append(rgb)
    return frames, segmentation, posed


def _visibility(
    frame: int,
    camera: Camera,
    segmentation: np.ndarray,
    markers: list[TrackedMarker],
    centres_m: np.ndarray,
) -> list[Visibility]:
    """True pixels of the marker centres (through the lens); visible when >= 30% of the disc's
    pixels show in the undistorted wide view's `segmentation`."""
    if not markers:
        return []
    wide = camera.wide()
    pixels = camera.pixels_from_points(centres_m)
    depths = depths_from_points(wide.P_world(), centres_m)
    counts = np.bincount(segmentation[segmentation >= 0].ravel())
    rows = []
    for marker, (u, v), depth in zip(markers, pixels, depths, strict=True):
        shown = counts[marker.body] if marker.body < len(counts) else 0
        disc_px = np.pi * (wide.focal_px() * marker.radius_m / max(depth, 1e-6)) ** 2
        inside = 0 <= u <= camera.width_px - 1 and 0 <= v <= camera.height_px - 1
        fraction = float(shown / disc_px) if depth > 0 and inside else 0.0
        visible = fraction >= VISIBLE_FRACTION
        rows.append(
            Visibility(frame, camera.name, marker.name, float(u), float(v), visible, fraction)
        )
    return rows
