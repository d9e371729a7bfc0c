"""Rendering one recording: pose the cell frame by frame, film it with every camera."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from workbench.simulation.camera import (
    Camera,
    add_noise,
    depths_from_points,
    pixels_from_points,
    render,
)
from workbench.simulation.recipe import LightingSpec, VideoSpec
from workbench.simulation.video import FrameWriter, video_path

VISIBLE_FRACTION = 0.3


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
    pose_frame: Callable[[int], None],
    folder: Path,
    rng: np.random.Generator,
    markers: list[TrackedMarker],
    progress: Callable[[int], None],
) -> tuple[list[Visibility], np.ndarray]:
    """Film `n_frames` frames (after `pose_frame(k)` sets up frame k) into `folder`.

    Returns the visibility rows and the markers' world centres per frame (N, M, 3), m.
    """
    writers = [
        FrameWriter(
            video_path(folder, c.name, video.codec),
            video.codec,
            video.fps,
            (c.width_px, c.height_px),
            video.quality,
        )
        for c in cameras
    ]
    rows: list[Visibility] = []
    centres_per_frame = []
    try:
        for frame in range(n_frames):
            pose_frame(frame)
            centres_m = np.array(
                [
                    p.getBasePositionAndOrientation(m.body, physicsClientId=client)[0]
                    for m in markers
                ]
            ).reshape(-1, 3)
            centres_per_frame.append(centres_m)
            for camera, writer in zip(cameras, writers, strict=True):
                rgb, segmentation = render(camera, lighting, client)
                writer.write(add_noise(rgb, video.noise_sigma, rng))
                rows += _visibility(frame, camera, segmentation, markers, centres_m)
            progress(frame + 1)
    finally:
        for writer in writers:
            writer.close()
    return rows, np.array(centres_per_frame).reshape(n_frames, len(markers), 3)


def _visibility(
    frame: int,
    camera: Camera,
    segmentation: np.ndarray,
    markers: list[TrackedMarker],
    centres_m: np.ndarray,
) -> list[Visibility]:
    """True pixels of the marker centres; visible when >= 30% of the disc's pixels show."""
    if not markers:
        return []
    P = camera.P_world()
    pixels = pixels_from_points(P, centres_m)
    depths = depths_from_points(P, centres_m)
    counts = np.bincount(segmentation[segmentation >= 0].ravel())
    rows = []
    for marker, (u, v), depth in zip(markers, pixels, depths, strict=True):
        shown = counts[marker.body] if marker.body < len(counts) else 0
        disc_px = np.pi * (camera.focal_px() * marker.radius_m / max(depth, 1e-6)) ** 2
        inside = 0 <= u <= camera.width_px - 1 and 0 <= v <= camera.height_px - 1
        fraction = float(shown / disc_px) if depth > 0 and inside else 0.0
        visible = fraction >= VISIBLE_FRACTION
        rows.append(
            Visibility(frame, camera.name, marker.name, float(u), float(v), visible, fraction)
        )
    return rows
