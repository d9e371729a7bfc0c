"""Segmentation figures: the object path coloured by segment kind with the constrained
segments' planes, and the speed profile."""

from __future__ import annotations

import math
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from workbench.model import PosePath, Segmentation
from workbench.report.drawing import (
    KIND_COLOURS,
    Picture,
    axes_3d,
    equal_aspect,
    kind_label,
    png,
    segment_points,
    valid_positions,
)
from workbench.report.runs import RunView


def _plane_patch(points: np.ndarray, plane: np.ndarray, margin_m: float = 0.02) -> np.ndarray:
    """Corners of a rectangle on `plane` under `points` (for drawing only)."""
    normal, offset = plane[:3], plane[3]
    on_plane = points - (points @ normal + offset)[:, None] * normal
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    first = np.cross(normal, helper)
    first /= np.linalg.norm(first)
    second = np.cross(normal, first)
    centre = on_plane.mean(axis=0)
    a, b = (on_plane - centre) @ first, (on_plane - centre) @ second
    corners = [(a.min(), b.min()), (a.max(), b.min()), (a.max(), b.max()), (a.min(), b.max())]
    return np.array(
        [
            centre
            + (s + math.copysign(margin_m, s)) * first
            + (t + math.copysign(margin_m, t)) * second
            for s, t in corners
        ]
    )


def segments_3d(poses: PosePath, segmentation: Segmentation, title: str) -> Figure:
    """The object path coloured by segment kind, with the constrained segments' planes."""
    figure, axes = axes_3d(title)
    positions = valid_positions(poses)
    axes.plot(*positions.T, color="#cccccc", linewidth=0.8)
    shown: set[str] = set()
    for segment in segmentation.segments:
        points = segment_points(poses, segment)
        if len(points) == 0:
            continue
        label = kind_label(segment.kind, shown)
        colour = KIND_COLOURS[segment.kind]
        if segment.kind == "rest":
            axes.scatter(*points.mean(axis=0), color=colour, s=30, label=label)
        else:
            axes.plot(*points.T, color=colour, linewidth=2.5, label=label)
        if segment.plane is not None:
            patch = Poly3DCollection([_plane_patch(points, segment.plane)], alpha=0.25)
            patch.set_facecolor(colour)
            axes.add_collection3d(patch)
    equal_aspect(axes, positions)
    axes.legend(fontsize=7)
    return figure


def speed_profile(poses: PosePath, segmentation: Segmentation | None, title: str) -> Figure:
    """Object speed over time (finite differences of the path), segments shaded by kind."""
    figure, axes = plt.subplots(figsize=(6, 2.4))
    positions = valid_positions(poses)
    speed = np.linalg.norm(np.gradient(positions, poses.times_s, axis=0), axis=-1)
    axes.plot(poses.times_s, speed, color="black", linewidth=1)
    if segmentation is not None:
        time_of = dict(zip(poses.frames.tolist(), poses.times_s.tolist(), strict=True))
        shown: set[str] = set()
        for segment in segmentation.segments:
            start, end = time_of.get(segment.start), time_of.get(segment.end)
            if start is None or end is None:
                continue
            label = kind_label(segment.kind, shown)
            axes.axvspan(start, end, color=KIND_COLOURS[segment.kind], alpha=0.25, label=label)
            axes.axvline(start, color="black", linewidth=0.5, linestyle=":")
        axes.legend(fontsize=7, loc="upper right")
    axes.set_xlabel("time (s)")
    axes.set_ylabel("speed (m/s)")
    axes.set_title(title, fontsize=9)
    return figure


def segment_pictures(view: RunView, demo: str) -> list[Picture]:
    """The object path coloured by segment kind with planes, and the speed profile."""
    poses, segmentation = view.poses[demo], view.segmentations.get(demo)
    pictures = []
    if segmentation is not None:
        figure = segments_3d(poses, segmentation, f"{demo}: object path by segment")
        pictures.append((png(figure), f"figure: segments 3D ({demo})"))
    figure = speed_profile(poses, segmentation, f"{demo}: speed")
    pictures.append((png(figure), f"figure: speed profile ({demo})"))
    return pictures


def segment_rows(
    demo: str, segmentation: Segmentation, poses: PosePath | None
) -> list[dict[str, Any]]:
    """One row per segment: kind, frames, duration, plane and its residual."""
    time_of = {}
    if poses is not None:
        time_of = dict(zip(poses.frames.tolist(), poses.times_s.tolist(), strict=True))
    rows = []
    for segment in segmentation.segments:
        start, end = time_of.get(segment.start), time_of.get(segment.end)
        rows.append(
            {
                "demo": demo,
                "kind": segment.kind,
                "start": segment.start,
                "end": segment.end,
                "duration_s": None if start is None or end is None else round(end - start, 3),
                "plane": None if segment.plane is None else np.round(segment.plane, 4).tolist(),
                "residual_mm": None
                if segment.residual_m is None
                else round(1000 * segment.residual_m, 3),
            }
        )
    return rows
