"""Tracker `kalman-blob`: colour blobs followed by a Kalman filter per marker and camera.

Each marker's constant-velocity filter (filterpy) predicts its next pixel; only a window
around the prediction, sized from the filter's innovation covariance, is searched, and
blobs outside the gate are rejected. A marker not found (occluded, or shrunk below a fraction
of its usual area by partial occlusion) keeps its prediction and is flagged `predicted`;
after a few missed frames it is searched frame-wide and re-acquired.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, fields

import numpy as np
from filterpy.kalman import KalmanFilter

from workbench.blobs import (
    COLOUR_PARAMETERS,
    Blob,
    ColourMatch,
    find_blobs,
    hsv_from_rgb,
    window_bounds,
)
from workbench.errors import WorkbenchError
from workbench.hookspecs import hookimpl
from workbench.model import PixelTracks
from workbench.scene import MarkerSpec
from workbench.stages import Parameter, Progress, StageImplementation
from workbench.video import VideoSource

WORKBENCH_HOOK_API = 1
WHOLE_AREA_FRACTION = 0.8  # blobs at least this fraction of the usual area update it
EMERGING_GROWTH = 1.2  # a marker coming out of hiding is taken once its blob grows less than this


class TrackingError(WorkbenchError):
    """A marker could not be tracked at all."""


@dataclass(frozen=True)
class TrackerSettings:
    """The tracker's parameters; `PARAMETERS` gives their units and meaning."""

    hue_tolerance_deg: float = ColourMatch.hue_tolerance_deg
    min_saturation: float = ColourMatch.min_saturation
    min_value: float = ColourMatch.min_value
    min_area_px: int = 4
    measurement_sigma_px: float = 0.5
    acceleration_sigma_px: float = 4.0
    gate_sigma: float = 5.0
    window_min_px: float = 10.0
    window_max_px: float = 80.0
    min_area_fraction: float = 0.5
    peer_area_fraction: float = 0.6
    reacquire_after: int = 2
    frame_wide_every: int = 2

    def colour_match(self, rgb: tuple[int, int, int]) -> ColourMatch:
        """The colour test for a marker of nominal colour `rgb`."""
        return ColourMatch.from_rgb(
            rgb,
            hue_tolerance_deg=self.hue_tolerance_deg,
            min_saturation=self.min_saturation,
            min_value=self.min_value,
        )


DESCRIPTIONS = {
    "min_area_px": ("px", "smallest blob taken for a marker (pixel count)"),
    "measurement_sigma_px": ("px", "noise of a blob centroid"),
    "acceleration_sigma_px": ("px", "per-frame change of a marker's image velocity"),
    "gate_sigma": ("", "largest Mahalanobis distance of a blob from the prediction"),
    "window_min_px": ("px", "smallest half-width of the search window"),
    "window_max_px": ("px", "largest half-width of the search window"),
    "min_area_fraction": ("", "a blob smaller than this fraction of the usual area is occluded"),
    "peer_area_fraction": ("", "a marker's usual area is at least this fraction of the others'"),
    "reacquire_after": ("frames", "missed frames before the marker is searched frame-wide"),
    "frame_wide_every": ("frames", "a lost marker is searched frame-wide every this many frames"),
}
PARAMETERS = COLOUR_PARAMETERS + tuple(
    Parameter(field.name, field.default, *DESCRIPTIONS[field.name])
    for field in fields(TrackerSettings)
    if field.name in DESCRIPTIONS
)


def constant_velocity_filter(settings: TrackerSettings, pixel: tuple[float, float]) -> KalmanFilter:
    """A filter with state (u, v, du, dv) per frame that measures (u, v), started at `pixel`."""
    kalman = KalmanFilter(dim_x=4, dim_z=2)
    kalman.F = np.array([[1, 0, 1, 0], [0, 1, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    kalman.H = np.eye(2, 4)
    kalman.R = np.eye(2) * settings.measurement_sigma_px**2
    white_acceleration = np.array([[0.25, 0.5], [0.5, 1.0]]) * settings.acceleration_sigma_px**2
    kalman.Q = np.kron(white_acceleration, np.eye(2))
    kalman.x = np.array([pixel[0], pixel[1], 0.0, 0.0])
    kalman.P = np.diag([settings.measurement_sigma_px**2] * 2 + [100.0, 100.0])
    return kalman


class MarkerTrack:
    """One marker in one camera: its filter, its usual blob area, its run of missed frames."""

    def __init__(self, colour: ColourMatch, settings: TrackerSettings) -> None:
        self.colour = colour
        self.settings = settings
        self.kalman: KalmanFilter | None = None
        self.area_px = 0.0
        self.last_area_px = 0.0
        self.candidate_pending = False
        self.missed = 0

    @property
    def is_lost(self) -> bool:
        """True until first found, and after `reacquire_after` missed frames."""
        return self.kalman is None or self.missed >= self.settings.reacquire_after

    @property
    def searches_whole_frame(self) -> bool:
        """A lost marker is searched frame-wide every `frame_wide_every` frames, and in the
        frame after one where a blob of its colour was found but not yet taken."""
        due = self.missed % self.settings.frame_wide_every == 0 or self.candidate_pending
        return self.is_lost and due

    def innovation_covariance(self) -> tuple[float, float, float]:
        """Covariance (px^2) of the next measurement about the prediction: (suu, suv, svv)."""
        covariance, noise = self.kalman.P, self.settings.measurement_sigma_px**2
        return covariance[0, 0] + noise, covariance[0, 1], covariance[1, 1] + noise

    def window(self) -> tuple[tuple[float, float], float]:
        """Centre and half-width (px) of the search window around the prediction."""
        suu, suv, svv = self.innovation_covariance()
        largest = 0.5 * (suu + svv) + np.hypot(0.5 * (suu - svv), suv)
        radius = self.settings.gate_sigma * np.sqrt(largest) + np.sqrt(self.area_px / np.pi)
        radius = min(max(radius, self.settings.window_min_px), self.settings.window_max_px)
        return (float(self.kalman.x[0]), float(self.kalman.x[1])), float(radius)

    def choose(self, blobs: Sequence[Blob]) -> Blob | None:
        """The blob that is this marker: inside the gate (or nearest when re-acquiring)."""
        if not blobs:
            return None
        if self.kalman is None:
            return blobs[0]
        suu, suv, svv = self.innovation_covariance()
        determinant = suu * svv - suv * suv
        u, v = self.kalman.x[0], self.kalman.x[1]

        def mahalanobis_squared(blob: Blob) -> float:
            du, dv = blob.u - u, blob.v - v
            return (svv * du * du - 2 * suv * du * dv + suu * dv * dv) / determinant

        best = min(blobs, key=mahalanobis_squared)
        if self.is_lost or mahalanobis_squared(best) <= self.settings.gate_sigma**2:
            return best
        return None

    def propose(self, blobs_for: Callable[[MarkerTrack], list[Blob]]) -> Blob | None:
        """Start a frame: predict, search, and return the blob that would be this marker."""
        if self.kalman is not None:
            self.kalman.predict()
        return self.choose(blobs_for(self))

    def settle(
        self, blob: Blob | None, peer_area_px: float
    ) -> tuple[tuple[float, float], bool, bool]:
        """End a frame with the proposed blob. Returns (pixel, visible, predicted).

        A blob smaller than `min_area_fraction` of the marker's usual area (its own, or a
        fraction of the other markers' when that is larger: a marker first seen partly
        hidden) is a partly occluded marker, whose centroid would be off: not taken.
        """
        usual = max(self.area_px, self.settings.peer_area_fraction * peer_area_px)
        emerging = self.missed > 0
        growing = blob is not None and blob.area_px > EMERGING_GROWTH * self.last_area_px
        if blob is not None:
            self.last_area_px = float(blob.area_px)
        whole = blob is not None and blob.area_px >= self.settings.min_area_fraction * usual
        self.candidate_pending = blob is not None
        if whole and not (emerging and growing):
            self._accept(blob, usual)
            return (blob.u, blob.v), True, False
        self.missed += 1
        if self.kalman is None:
            return (np.nan, np.nan), False, False
        return (float(self.kalman.x[0]), float(self.kalman.x[1])), False, True

    def _accept(self, blob: Blob, usual_area_px: float) -> None:
        if self.kalman is None:
            self.kalman = constant_velocity_filter(self.settings, (blob.u, blob.v))
            self.area_px = float(blob.area_px)
        else:
            self.kalman.update(np.array([blob.u, blob.v]))
            if blob.area_px >= WHOLE_AREA_FRACTION * usual_area_px:
                self.area_px = 0.8 * self.area_px + 0.2 * blob.area_px
        self.missed = 0


def peer_area(tracks: Sequence[MarkerTrack], proposed: Sequence[Blob | None]) -> float:
    """Median usual area (px) of the markers in this frame: a tracked marker's running area,
    a newly found one's blob area; 0 when none is found."""
    areas = [
        track.area_px if track.kalman is not None else blob.area_px
        for track, blob in zip(tracks, proposed, strict=True)
        if blob is not None
    ]
    return float(np.median(areas)) if areas else 0.0


class FrameSearch:
    """Blob search in one frame; the whole frame is converted to HSV at most once."""

    def __init__(self, frame: np.ndarray, min_area_px: int) -> None:
        self.frame = frame
        self.min_area_px = min_area_px
        self._whole_hsv: np.ndarray | None = None
        self.size_px = (frame.shape[1], frame.shape[0])

    def __call__(self, track: MarkerTrack) -> list[Blob]:
        if track.searches_whole_frame:
            if self._whole_hsv is None:
                self._whole_hsv = hsv_from_rgb(self.frame)
            return find_blobs(self._whole_hsv, track.colour, self.min_area_px)
        if track.kalman is None:
            return []
        centre, radius = track.window()
        left, top, right, bottom = window_bounds(centre, radius, self.size_px)
        if right <= left or bottom <= top:
            return []
        hsv = hsv_from_rgb(np.ascontiguousarray(self.frame[top:bottom, left:right]))
        return find_blobs(hsv, track.colour, self.min_area_px, origin=(left, top))


class KalmanBlobTracker:
    """The `kalman-blob` tracker."""

    def __init__(self, **parameters: float) -> None:
        self.settings = TrackerSettings(**parameters)

    def track(
        self,
        videos: Mapping[str, VideoSource],
        markers: Sequence[MarkerSpec],
        fps: float,
        progress: Progress,
    ) -> PixelTracks:
        """Track every marker in every camera's video."""
        cameras = list(videos)
        frame_count = next(iter(videos.values())).frame_count
        shape = (len(cameras), len(markers), frame_count)
        pixels, visible, predicted = (
            np.full((*shape, 2), np.nan),
            np.zeros(shape, bool),
            np.zeros(shape, bool),
        )
        for index, camera in enumerate(cameras):
            label = f"tracking {camera}"
            results = self.track_video(
                videos[camera].frames(), markers, frame_count, label, progress
            )
            pixels[index], visible[index], predicted[index] = results
        self._check_seen(videos, markers, visible)
        return PixelTracks(
            cameras, [marker.name for marker in markers], fps, pixels, visible, predicted
        )

    def track_video(
        self,
        frames: Iterable[np.ndarray],
        markers: Sequence[MarkerSpec],
        frame_count: int,
        label: str = "tracking",
        progress: Progress | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Track markers through frames: pixels [M, F, 2], visible [M, F], predicted [M, F]."""
        tracks = [
            MarkerTrack(self.settings.colour_match(m.color_rgb), self.settings) for m in markers
        ]
        pixels = np.full((len(markers), frame_count, 2), np.nan)
        visible = np.zeros((len(markers), frame_count), bool)
        predicted = np.zeros((len(markers), frame_count), bool)
        for frame_index, frame in enumerate(frames):
            search = FrameSearch(frame, self.settings.min_area_px)
            proposed = [track.propose(search) for track in tracks]
            peers = peer_area(tracks, proposed)
            for marker_index, (track, blob) in enumerate(zip(tracks, proposed, strict=True)):
                (
                    pixels[marker_index, frame_index],
                    visible[marker_index, frame_index],
                    predicted[marker_index, frame_index],
                ) = track.settle(blob, peers)
            if progress is not None and (frame_index % 25 == 0 or frame_index == frame_count - 1):
                progress(label, frame_index + 1, frame_count)
        return pixels, visible, predicted

    @staticmethod
    def _check_seen(
        videos: Mapping[str, VideoSource], markers: Sequence[MarkerSpec], visible: np.ndarray
    ) -> None:
        """A marker no camera ever sees is an error (a marker one camera misses is not: it
        may be hidden from that camera throughout)."""
        seen = visible.any(axis=(0, 2))
        never = [marker for marker, found in zip(markers, seen, strict=True) if not found]
        if never:
            listing = ", ".join(f"'{m.name}' (RGB {list(m.color_rgb)})" for m in never)
            paths = ", ".join(str(video.path) for video in videos.values())
            frames = next(iter(videos.values())).frame_count
            raise TrackingError(
                f"marker {listing} never found in any of the {frames} frames of {paths}; "
                "check its colour in scene.toml and that it is in view"
            )


@hookimpl
def workbench_trackers() -> list[StageImplementation]:
    return [
        StageImplementation(
            name="kalman-blob",
            factory=KalmanBlobTracker,
            description="colour blobs, Kalman-predicted search windows, occlusion flags",
            parameters=PARAMETERS,
        )
    ]
