"""Tracking figures: the tracked markers on a demonstration frame, and their visibility."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from workbench.model import PixelTracks
from workbench.report.drawing import Picture, image_axes, marker_colours, png, video_frame
from workbench.report.runs import RunView

STATE_COLOURS = ("#d62728", "#ffbf00", "#2ca02c")  # lost, predicted, detected


def _draw_marker(axes: Any, u: float, v: float, colour: Any, detected: bool) -> None:
    """A marker's pixel: a circle when detected, a square when predicted (white or black
    outline under the marker's colour)."""
    shape, size, under = ("o", 9, "white") if detected else ("s", 12, "black")
    axes.plot(u, v, shape, markersize=size, markerfacecolor="none", color=under, mew=2.5)
    axes.plot(u, v, shape, markersize=size, markerfacecolor="none", color=colour, mew=1.5)


def tracks_on_frame(
    image: np.ndarray,
    tracks: PixelTracks,
    camera: str,
    frame: int,
    colours: Mapping[str, Any],
    trail_frames: int = 20,
    zoom_px: float = 60.0,
) -> Figure:
    """A video frame with each marker: detected (circle) or predicted (square), its recent
    path and its name; the view is cropped to the markers plus `zoom_px` (0: whole frame)."""
    c = tracks.camera_names.index(camera)
    figure, axes = image_axes(image, f"{camera}, frame {frame}: o detected, □ predicted")
    start = max(0, frame - trail_frames)
    for m, name in enumerate(tracks.marker_names):
        colour = colours[name]
        trail = tracks.pixels_px[c, m, start : frame + 1]
        axes.plot(trail[:, 0], trail[:, 1], "-", color=colour, linewidth=1, alpha=0.7)
        u, v = tracks.pixels_px[c, m, frame]
        if not np.isfinite(u):
            continue
        _draw_marker(axes, u, v, colour, bool(tracks.visible[c, m, frame]))
        axes.annotate(name, (u, v), xytext=(6, -6), textcoords="offset points", fontsize=7)
    seen = tracks.pixels_px[c, :, frame]
    seen = seen[np.all(np.isfinite(seen), axis=-1)]
    if zoom_px and len(seen):
        low, high = seen.min(axis=0) - zoom_px, seen.max(axis=0) + zoom_px
        axes.set_xlim(max(low[0], 0), min(high[0], image.shape[1]))
        axes.set_ylim(min(high[1], image.shape[0]), max(low[1], 0))
    return figure


def visibility_chart(tracks: PixelTracks, frame: int | None = None) -> Figure:
    """Per camera, each marker's state over the frames: detected, predicted or lost."""
    cameras = len(tracks.camera_names)
    height_in = 0.35 * len(tracks.marker_names) * cameras + 0.8
    figure, axes = plt.subplots(
        cameras, 1, figsize=(6, height_in), squeeze=False, gridspec_kw={"hspace": 0.5}
    )
    state = np.where(tracks.visible, 2, np.where(tracks.predicted, 1, 0))
    colours = matplotlib.colors.ListedColormap(STATE_COLOURS)
    for c, camera in enumerate(tracks.camera_names):
        ax = axes[c, 0]
        ax.imshow(state[c], aspect="auto", cmap=colours, vmin=0, vmax=2, interpolation="nearest")
        ax.set_yticks(range(len(tracks.marker_names)), tracks.marker_names, fontsize=7)
        ax.set_title(f"{camera}: green detected, amber predicted, red lost", fontsize=8)
        if frame is not None:
            ax.axvline(frame, color="black", linewidth=1)
    axes[-1, 0].set_xlabel("frame")
    return figure


def tracking_pictures(
    view: RunView, demo: str, frame: int, zoom_px: float = 60.0, chart: bool = True
) -> list[Picture]:
    """The tracked markers on each camera's frame, and the visibility chart."""
    tracks = view.tracks[demo]
    colours = marker_colours(view.scene, tracks.marker_names)
    pictures = [
        (
            png(
                tracks_on_frame(
                    video_frame(view.scene, demo, camera, frame),
                    tracks,
                    camera,
                    frame,
                    colours,
                    zoom_px=zoom_px,
                )
            ),
            f"figure: tracks on {camera} frame {frame} ({demo})",
        )
        for camera in tracks.camera_names
    ]
    if chart:
        pictures.append(
            (png(visibility_chart(tracks, frame)), f"figure: tracking visibility ({demo})")
        )
    return pictures


def tracking_rows(demo: str, tracks: PixelTracks) -> list[dict[str, Any]]:
    """Per camera and marker: the fractions of frames detected and predicted, frames lost."""
    return [
        {
            "demo": demo,
            "camera": camera,
            "marker": marker,
            "visible_fraction": round(float(tracks.visible[c, m].mean()), 3),
            "predicted_fraction": round(float(tracks.predicted[c, m].mean()), 3),
            "lost_frames": int((~tracks.visible[c, m] & ~tracks.predicted[c, m]).sum()),
        }
        for c, camera in enumerate(tracks.camera_names)
        for m, marker in enumerate(tracks.marker_names)
    ]
