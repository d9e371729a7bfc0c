"""Plugins whose output breaks its stage's contract: each stops the run with one message
naming the stage, the implementation and the field, before anything lands in the run folder.

The misbehaving implementations are registered, for the catalogue's command, by the plugin
module `PLUGIN`."""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Callable
from typing import Any

import numpy as np

from bad_input.case import Case
from workbench.api import PixelTracks, StageImplementation
from workbench.framework.hookspecs import HOOK_API_VERSION, hookimpl


def tracks_of(videos: dict, markers: list, fps: float) -> PixelTracks:
    """Well-formed tracks: marker i of every camera at its own pixel, seen in every frame."""
    cameras, frames = list(videos), next(iter(videos.values())).frame_count
    pixels = np.zeros((len(cameras), len(markers), frames, 2))
    pixels[..., 0] = np.arange(len(markers))[None, :, None] * 3.0 + 2.0
    pixels[..., 1] = 5.0
    seen = np.ones(pixels.shape[:3], dtype=bool)
    return PixelTracks(cameras, [m.name for m in markers], fps, pixels, seen, ~seen)


def tracker(change: Callable[[PixelTracks], Any]) -> type:
    """A tracker class returning `change` of well-formed tracks."""

    class Tracker:
        def track(self, videos, markers, fps, progress):
            return change(tracks_of(videos, markers, fps))

    return Tracker


def _swapped(tracks: PixelTracks) -> PixelTracks:
    return dataclasses.replace(tracks, camera_names=tracks.camera_names[::-1])


def _nan_where_seen(tracks: PixelTracks) -> PixelTracks:
    pixels = tracks.pixels_px.copy()
    pixels[0, 1, 2] = np.nan
    return dataclasses.replace(tracks, pixels_px=pixels)


def _outside(tracks: PixelTracks) -> PixelTracks:
    pixels = tracks.pixels_px.copy()
    pixels[1, 0, 0] = (500.0, 5.0)
    return dataclasses.replace(tracks, pixels_px=pixels)


def _short(tracks: PixelTracks) -> PixelTracks:
    cut = {f: getattr(tracks, f)[:, :, :3] for f in ("pixels_px", "visible", "predicted")}
    return dataclasses.replace(tracks, **cut)


TRACKERS = {
    "returns-none": tracker(lambda tracks: None),
    "returns-a-dict": tracker(lambda tracks: {"pixels": tracks.pixels_px}),
    "cameras-swapped": tracker(_swapped),
    "nan-where-seen": tracker(_nan_where_seen),
    "outside-the-image": tracker(_outside),
    "three-frames": tracker(_short),
    "other-fps": tracker(lambda tracks: dataclasses.replace(tracks, fps=30.0)),
}


class NoCalibration:
    def calibrate(self, scene, progress):
        return []


def _registered() -> types.ModuleType:
    module = types.ModuleType("misbehaving_plugins")
    module.WORKBENCH_HOOK_API = HOOK_API_VERSION
    module.workbench_trackers = hookimpl(
        lambda: [StageImplementation(name, cls, "misbehaves") for name, cls in TRACKERS.items()]
    )
    module.workbench_calibrators = hookimpl(
        lambda: [StageImplementation("returns-a-list", NoCalibration, "misbehaves")]
    )
    return module


PLUGIN = _registered()


def misbehaving(name: str, command: tuple[str, ...], expected: tuple[str, ...]) -> Case:
    """A case run with the misbehaving implementations of `PLUGIN` installed."""
    return Case(name, command, expected, plugin=PLUGIN)


def run_with_tracker(name: str) -> tuple[str, ...]:
    return ("run", "{scene}", "--out", "{out}", "--tracker", name)


PLUGIN_OUTPUT_CASES = [
    misbehaving(
        "tracker returns nothing",
        run_with_tracker("returns-none"),
        ("tracker 'returns-none', demonstration 'demo1'", "returned None", "PixelTracks"),
    ),
    misbehaving(
        "tracker returns a dict",
        run_with_tracker("returns-a-dict"),
        ("tracker 'returns-a-dict'", "returned a dict", "expected a PixelTracks"),
    ),
    misbehaving(
        "tracker swaps the cameras",
        run_with_tracker("cameras-swapped"),
        ("tracker 'cameras-swapped'", "camera_names ['cam1', 'cam0']", "['cam0', 'cam1']"),
    ),
    misbehaving(
        "tracker sees a marker at NaN",
        run_with_tracker("nan-where-seen"),
        ("tracker 'nan-where-seen'", "NaN", "camera 'cam0', marker 'green', frame 2"),
    ),
    misbehaving(
        "tracker sees a marker outside the image",
        run_with_tracker("outside-the-image"),
        ("tracker 'outside-the-image'", "(500.0, 5.0)", "32x24 image"),
    ),
    misbehaving(
        "tracker returns too few frames",
        run_with_tracker("three-frames"),
        ("tracker 'three-frames'", "3 frames", "the recording's 5"),
    ),
    misbehaving(
        "tracker returns another frame rate",
        run_with_tracker("other-fps"),
        ("tracker 'other-fps'", "fps 30.0", "15.0"),
    ),
    misbehaving(
        "calibrator returns a list",
        ("calibrate", "{scene}", "--out", "{out}", "--calibrator", "returns-a-list"),
        ("calibrator 'returns-a-list'", "returned a list", "expected a Calibration"),
    ),
]
