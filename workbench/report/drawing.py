"""What every stage's figures share: matplotlib set up for static PNG images, 3D axes, colours,
the video frame under a picture, and Markdown tables.

Plotting uses matplotlib with the Agg backend: figures are rendered to static PNG images,
which need no display (headless servers, CI), survive `marimo export html` and are viewable
offline (no JavaScript plotting library fetched from a CDN).
"""

from __future__ import annotations

import io
import math
from typing import Any

import cv2
import matplotlib

matplotlib.use("Agg")  # static images: headless, exportable, offline (see the module docstring)

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from workbench.model import PosePath, Segment
from workbench.scene import Scene

FIGURE_DPI = 80
PNG_COMPRESSION = 6  # zlib level, as matplotlib saves
KIND_COLOURS = {"rest": "#8c8c8c", "constrained": "#1f77b4", "unconstrained": "#ff7f0e"}
OTHER_KIND_COLOUR = "#17becf"

Picture = tuple[bytes, str]
"""A figure as PNG bytes and its alt text ("figure: ..."), which names it in the page."""


def png(figure: Figure, pad_in: float = 0.1) -> bytes:
    """The figure as PNG bytes, cropped to what is drawn (plus `pad_in`); the figure is closed.

    The figure is drawn once and the image cropped to its tight box, where
    `savefig(bbox_inches="tight")` lays it out once more to find that box; a figure drawing
    beyond its own edges (a legend placed outside, say) is drawn again into a canvas grown to
    the box already found.
    """
    figure.set_dpi(FIGURE_DPI)
    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    box = figure.get_tightbbox(canvas.get_renderer()).padded(pad_in)
    image = np.asarray(canvas.buffer_rgba())
    height, width = image.shape[:2]
    left, right = box.x0 * FIGURE_DPI, box.x1 * FIGURE_DPI
    top, bottom = height - box.y1 * FIGURE_DPI, height - box.y0 * FIGURE_DPI
    if min(left, top) < -1 or right > width + 1 or bottom > height + 1:
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=FIGURE_DPI, bbox_inches=box)
        plt.close(figure)
        return buffer.getvalue()
    plt.close(figure)
    rows = slice(max(int(top), 0), min(math.ceil(bottom), height))
    columns = slice(max(int(left), 0), min(math.ceil(right), width))
    crop = cv2.cvtColor(image[rows, columns], cv2.COLOR_RGBA2BGRA)
    return cv2.imencode(".png", crop, [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION])[1].tobytes()


def image_axes(image: np.ndarray, title: str, width_in: float = 5.0) -> tuple[Figure, Any]:
    """A figure showing `image` [H, W, 3] with a title and no axes."""
    height, width = image.shape[:2]
    figure, axes = plt.subplots(figsize=(width_in, width_in * height / width + 0.4))
    axes.imshow(image)
    axes.set_title(title, fontsize=9)
    axes.set_axis_off()
    return figure, axes


def axes_3d(title: str, size: tuple[float, float] = (5.0, 4.2)) -> tuple[Figure, Any]:
    """A figure with one titled 3D axes, its axes named in metres."""
    figure = plt.figure(figsize=size)
    return figure, labelled_3d(figure.add_subplot(projection="3d"), title)


def labelled_3d(axes: Any, title: str) -> Any:
    """3D axes titled, their axes named in metres."""
    axes.set_title(title, fontsize=9)
    axes.set_xlabel("x (m)", fontsize=7)
    axes.set_ylabel("y (m)", fontsize=7)
    axes.set_zlabel("z (m)", fontsize=7)
    axes.tick_params(labelsize=6)
    return axes


def equal_aspect(axes: Any, points: np.ndarray) -> None:
    """Equal scales on the 3D axes, spanning the finite `points` [N, 3]."""
    points = points[np.all(np.isfinite(points), axis=-1)]
    if len(points) == 0:
        return
    centre = (points.max(axis=0) + points.min(axis=0)) / 2
    half = max(float((points.max(axis=0) - points.min(axis=0)).max()) / 2, 0.01)
    axes.set_xlim(centre[0] - half, centre[0] + half)
    axes.set_ylim(centre[1] - half, centre[1] + half)
    axes.set_zlim(centre[2] - half, centre[2] + half)


def kind_label(kind: str, shown: set[str]) -> str | None:
    """The legend label of `kind` the first time it is drawn, None after."""
    if kind in shown:
        return None
    shown.add(kind)
    return kind


def valid_positions(poses: PosePath) -> np.ndarray:
    """The path's positions [frame, xyz], NaN where the pose is invalid."""
    return np.where(poses.valid[:, None], poses.positions_m, np.nan)


def segment_points(poses: PosePath, segment: Segment) -> np.ndarray:
    """The valid positions of the path's frames in `segment` (start to end, inclusive)."""
    inside = (poses.frames >= segment.start) & (poses.frames <= segment.end) & poses.valid
    return poses.positions_m[inside]


def video_frame(scene: Scene, demo: str, camera: str, frame: int) -> np.ndarray:
    """One RGB frame of a demonstration's video (the frame clipped to the video)."""
    video = scene.demonstrations[demo].videos[camera]
    frame = int(np.clip(frame, 0, video.frame_count - 1))
    return next(iter(video.frames(frame, frame + 1)))


def marker_colours(scene: Scene | None, names: list[str]) -> dict[str, tuple[float, ...]]:
    """Each marker's colour from scene.toml (matplotlib RGB 0..1), tab10 when unknown."""
    known = {}
    if scene is not None:
        for marker in (*scene.object.markers, *scene.hand_markers):
            known[marker.name] = tuple(channel / 255 for channel in marker.color_rgb)
    palette = plt.get_cmap("tab10")
    return {name: known.get(name, palette(i % 10)) for i, name in enumerate(names)}


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """A Markdown table of `rows` (static HTML once rendered: survives export as is)."""
    if not rows:
        return "_(none)_"
    columns = list(rows[0])
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        cells = ["" if row.get(c) is None else str(row.get(c)) for c in columns]
        lines.append("| " + " | ".join(cell.replace("|", "/") for cell in cells) + " |")
    return "\n".join(lines)
