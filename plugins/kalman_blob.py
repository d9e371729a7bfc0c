"""Tracker `kalman-blob`: colour blobs followed by a Kalman filter per marker and camera.

Each marker's constant-velocity filter predicts its next pixel (filterpy; a camera's markers
run as one block-diagonal filter); only a window around the prediction, sized from the
filter's innovation covariance, is searched, and blobs outside the gate are rejected. A
marker not found (occluded, or shrunk below a fraction of its usual area by partial
occlusion) keeps its prediction and is flagged `predicted`; after a few missed frames it is
searched frame-wide and re-acquired. The windows of all markers in a frame are searched in
one pass, and video is decoded in a background thread while frames are tracked. Each camera's
white balance is fitted from its first frames and undone before colours are matched
(`workbench.vision.colour`).
"""

from __future__ import annotations

import functools
import itertools
import math
import statistics
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
from filterpy.kalman import KalmanFilter

from workbench.api import (
    MarkerSpec,
    PixelTracks,
    Progress,
    StageImplementation,
    StageInputError,
    hookimpl,
    parameters_of,
    setting,
)
from workbench.vision.blobs import (
    COLOUR_PARAMETERS,
    Blob,
    Bounds,
    ColourMatch,
    WindowSearch,
    hsv_from_rgb,
    window_bounds,
)
from workbench.vision.colour import WhiteBalance, white_balance_of_frames
from workbench.vision.video import VideoSource, prefetched

WORKBENCH_HOOK_API = 1
WHOLE_AREA_FRACTION = 0.8  # blobs at least this fraction of the usual area update it
EMERGING_GROWTH = 1.2  # a marker coming out of hiding is taken once its blob grows less than this
RIM_PX = 1.5  # beyond a blob's disc, the band where its colour blends with its background
CANDIDATE_MARGIN = 2  # sampled pixels around a candidate region that its window also holds


class TrackingError(StageInputError):
    """A marker could not be tracked at all."""


@dataclass(frozen=True)
class TrackerSettings:
    """The tracker's parameters; `PARAMETERS` gives their units and meaning."""

    hue_tolerance_deg: float = ColourMatch.hue_tolerance_deg
    min_saturation: float = ColourMatch.min_saturation
    min_value: float = ColourMatch.min_value
    min_area_px: int = setting(4, "px", "smallest blob taken for a marker (pixel count)", low=1)
    measurement_sigma_px: float = setting(0.5, "px", "noise of a blob centroid", above=0)
    acceleration_sigma_px: float = setting(
        4.0, "px", "per-frame change of a marker's image velocity", above=0
    )
    gate_sigma: float = setting(
        5.0, "", "largest Mahalanobis distance of a blob from the prediction", above=0
    )
    window_min_px: float = setting(10.0, "px", "smallest half-width of the search window", above=0)
    window_max_px: float = setting(80.0, "px", "largest half-width of the search window", above=0)
    min_area_fraction: float = setting(
        0.5, "", "a blob smaller than this fraction of the usual area is occluded", low=0, high=1
    )
    peer_area_fraction: float = setting(
        0.6, "", "a marker's usual area is at least this fraction of the others'", low=0, high=1
    )
    reacquire_after: int = setting(
        2, "frames", "missed frames before the marker is searched frame-wide", low=1
    )
    frame_wide_every: int = setting(
        2, "frames", "a lost marker is searched frame-wide every this many frames", low=1
    )
    colour_frames: int = setting(
        10, "frames", "first frames whose blobs fit the camera's white balance", low=1
    )
    neutral_gain_tolerance: float = setting(
        0.08, "", "white-balance gains within this fraction of 1 are taken as 1", low=0
    )

    def white_balance(
        self,
        frames: Sequence[np.ndarray],
        markers: Sequence[MarkerSpec],
        other_colours: Sequence[tuple[int, int, int]] = (),
    ) -> WhiteBalance:
        """The camera's white balance fitted from its first frames' blobs of the markers'
        colours and the other colours in view (a blob of a colour the fit is not told of can
        stand in for a hidden marker under wrong gains: a robot's magenta marker for the
        purple index fingertip with the red gain at 1.6)."""
        colours = [marker.color_rgb for marker in markers] + list(other_colours)
        matches = [self.colour_match(marker.color_rgb) for marker in markers]
        return white_balance_of_frames(
            frames, colours, self.min_area_px, self.neutral_gain_tolerance, matches
        )

    def smallest_taken_px(self, tracks: Sequence[MarkerTrack]) -> float:
        """The smallest blob a lost marker takes whole (`MarkerTrack.settle`): a
        `min_area_fraction` of its usual area, a `peer_area_fraction` of the median of the
        markers' running areas (`min_area_px` at least; that alone before any is seen)."""
        areas = [track.area_px for track in tracks if track.started]
        peers = statistics.median(areas) if areas else 0.0
        return max(self.min_area_px, self.min_area_fraction * self.peer_area_fraction * peers)

    def colour_match(self, rgb: tuple[int, int, int]) -> ColourMatch:
        """The colour test for a marker of nominal colour `rgb`."""
        return ColourMatch.from_rgb(
            rgb,
            hue_tolerance_deg=self.hue_tolerance_deg,
            min_saturation=self.min_saturation,
            min_value=self.min_value,
        )


PARAMETERS = COLOUR_PARAMETERS + parameters_of(TrackerSettings)


Outcome = tuple[tuple[float, float], bool, bool]  # a marker's pixel, visible, predicted


class Prediction(NamedTuple):
    """A marker's predicted pixel (px) and the variance (px^2) of its next measurement about
    it, the same along u and v."""

    u: float
    v: float
    variance_px2: float


def constant_velocity_filter(settings: TrackerSettings, count: int) -> KalmanFilter:
    """One filterpy filter for `count` markers: each marker's position and rate (px, px per
    frame) along an image axis is a block of its own (block-diagonal F, Q, H, R), so the
    markers never couple. The two axes follow the same model, so they share the covariance:
    the state holds them as two columns, u and v, and measurements are rows (u, v)."""
    white_acceleration = np.array([[0.25, 0.5], [0.5, 1.0]]) * settings.acceleration_sigma_px**2
    kalman = KalmanFilter(dim_x=2 * count, dim_z=count)
    kalman.F = np.kron(np.eye(count), [[1.0, 1.0], [0.0, 1.0]])
    kalman.H = np.kron(np.eye(count), [[1.0, 0.0]])
    kalman.R = np.eye(count) * settings.measurement_sigma_px**2
    kalman.Q = np.kron(np.eye(count), white_acceleration)
    kalman.x = np.zeros((2 * count, 2))
    kalman.inv = inverse_of_diagonal  # one measured row per marker, and no coupling: S is diagonal
    return kalman


def inverse_of_diagonal(matrix: np.ndarray) -> np.ndarray:
    """The inverse of a diagonal matrix."""
    return _identity(len(matrix)) / matrix.diagonal()


@functools.cache
def _identity(size: int) -> np.ndarray:
    """The identity matrix of `size` (read-only: it is shared)."""
    identity = np.eye(size)
    identity.flags.writeable = False
    return identity


class CameraFilters:
    """The constant-velocity Kalman filters of every marker in one camera, run as one filterpy
    filter whose blocks never couple: one predict and one update per frame for all markers."""

    def __init__(self, settings: TrackerSettings, count: int) -> None:
        self.noise_px2 = settings.measurement_sigma_px**2
        self.kalman = constant_velocity_filter(settings, count)
        self._measurement_models: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}

    def start(self, marker: int, pixel: tuple[float, float]) -> None:
        """Start a marker's filter at `pixel`, at rest."""
        block = slice(2 * marker, 2 * marker + 2)
        self.kalman.x[block] = [pixel, (0.0, 0.0)]
        self.kalman.P[block, block] = np.diag([self.noise_px2, 100.0])

    def predict(self) -> list[Prediction]:
        """Advance every marker one frame; their predictions."""
        self.kalman.predict()
        positions = self.kalman.x[::2]
        variances = self.kalman.P.diagonal()[::2] + self.noise_px2
        return list(
            map(Prediction, positions[:, 0].tolist(), positions[:, 1].tolist(), variances.tolist())
        )

    def update(self, measured: Mapping[int, tuple[float, float]]) -> None:
        """Correct the markers measured this frame (marker index -> pixel)."""
        if measured:
            R, H = self._measuring(tuple(measured))
            self.kalman.update(np.array(list(measured.values())), R=R, H=H)

    def _measuring(self, markers: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """The measurement noise and matrix of a set of measured markers (kept: a camera sees
        the same few sets again and again)."""
        if markers not in self._measurement_models:
            rows = list(markers)
            self._measurement_models[markers] = (
                self.kalman.R[np.ix_(rows, rows)],
                self.kalman.H[rows],
            )
        return self._measurement_models[markers]

    def rate(self, marker: int) -> tuple[float, float]:
        """A marker's estimated pixel rate (px per frame)."""
        du, dv = self.kalman.x[2 * marker + 1]
        return float(du), float(dv)


class MarkerTrack:
    """One marker in one camera: its filter, its usual blob area, its run of missed frames."""

    def __init__(
        self, colour: ColourMatch, settings: TrackerSettings, filters: CameraFilters, index: int
    ) -> None:
        self.colour = colour
        self.settings = settings
        self.filters = filters
        self.index = index
        self.started = False
        self.area_px = 0.0
        self.last_area_px = 0.0
        self.candidate_pending = False
        self.missed = 0

    @property
    def is_lost(self) -> bool:
        """True until first found, and after `reacquire_after` missed frames."""
        return not self.started or self.missed >= self.settings.reacquire_after

    def due_frame_wide(self, frame_index: int) -> bool:
        """Lost markers are searched frame-wide every `frame_wide_every` frames, all in the
        same frames (which share the sampled frame), and a lost marker also in the frame after
        one where a blob of its colour was found but not yet taken."""
        return frame_index % self.settings.frame_wide_every == 0 or self.candidate_pending

    def window(self, prediction: Prediction, size_px: tuple[int, int]) -> Bounds:
        """The search window around the prediction, in an image of `size_px`: as wide as the
        gate and the marker's blob, within the settings' limits."""
        spread = math.sqrt(prediction.variance_px2)
        radius = self.settings.gate_sigma * spread + math.sqrt(self.area_px / math.pi)
        radius = min(max(radius, self.settings.window_min_px), self.settings.window_max_px)
        return window_bounds((prediction.u, prediction.v), radius, size_px)

    def gated_distance(self, blob: Blob, prediction: Prediction) -> float | None:
        """The blob's squared Mahalanobis distance from the prediction; None outside the gate."""
        du, dv = blob.u - prediction.u, blob.v - prediction.v
        squared = (du * du + dv * dv) / prediction.variance_px2
        return squared if squared <= self.settings.gate_sigma**2 else None

    def settle(
        self, blob: Blob | None, peer_area_px: float, prediction: Prediction
    ) -> tuple[tuple[float, float], bool, bool]:
        """End a frame with the proposed blob. Returns (pixel, visible, predicted); a visible
        pixel is the measurement the marker's filter is then updated with.

        A blob smaller than `min_area_fraction` of the marker's usual area (its own, or a
        fraction of the other markers' when that is larger: a marker first seen partly
        hidden) is a partly occluded marker, whose centroid would be off: not taken.
        """
        own = 0.0 if self.is_lost else self.area_px  # stale once lost: it may have come nearer
        usual = max(own, self.settings.peer_area_fraction * peer_area_px)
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
        if not self.started:
            return (np.nan, np.nan), False, False
        return (prediction.u, prediction.v), False, True

    def _accept(self, blob: Blob, usual_area_px: float) -> None:
        if not self.started:
            self.filters.start(self.index, (blob.u, blob.v))
            self.started = True
            self.area_px = float(blob.area_px)
        elif blob.area_px >= WHOLE_AREA_FRACTION * usual_area_px:
            self.area_px = 0.8 * self.area_px + 0.2 * blob.area_px
        self.missed = 0


def assigned(
    tracks: Sequence[MarkerTrack],
    found: Sequence[Sequence[Blob]],
    predictions: Sequence[Prediction],
) -> list[Blob | None]:
    """Each marker's blob among those its search found, no blob for two markers (markers of
    close colours find each other's) and no blob on the rim of one taken (`_on_rim`): first
    the tracked markers, each the blob nearest its prediction inside the gate, the closest
    pairs first; then the lost or new markers (their predictions stale), each the blob nearest
    its colour in hue, the closest pairs first."""
    tracked, lost = [], []
    for index, (track, blobs, prediction) in enumerate(
        zip(tracks, found, predictions, strict=True)
    ):
        for blob in blobs:
            if track.is_lost:
                lost.append((abs(blob.hue_offset_deg), -blob.area_px, index, blob))
            elif (distance := track.gated_distance(blob, prediction)) is not None:
                tracked.append((distance, 0, index, blob))
    chosen: list[Blob | None] = [None] * len(tracks)
    taken: list[Blob] = []
    for _, _, index, blob in sorted(tracked, key=_rank) + sorted(lost, key=_rank):
        if chosen[index] is None and not _on_rim(blob, taken):
            chosen[index] = blob
            taken.append(blob)
    return chosen


def _rank(pair: tuple[float, int, int, Blob]) -> tuple[float, int, int]:
    return pair[:3]


def _on_rim(blob: Blob, others: Sequence[Blob]) -> bool:
    """True when `blob`'s centre lies within `RIM_PX` of the disc of one of `others` (its
    area's radius): the same blob, found by another marker's search, or the rim where that
    marker's colour blends with the carton's into a third hue (a green marker's rim on a tan
    carton is lime)."""
    return any(
        math.hypot(blob.u - other.u, blob.v - other.v)
        <= math.sqrt(other.area_px / math.pi) + RIM_PX
        for other in others
    )


def _within_a_pixel(blob: Blob, others: Sequence[Blob]) -> bool:
    """True when one of `others` is within 1 px of `blob`: the same blob, found by another
    marker's search."""
    return any((blob.u - other.u) ** 2 + (blob.v - other.v) ** 2 <= 1.0 for other in others)


def peer_area(tracks: Sequence[MarkerTrack], proposed: Sequence[Blob | None]) -> float:
    """Median usual area (px) of the markers in this frame: a tracked marker's running area,
    a newly found one's blob area; 0 when none is found."""
    areas = [
        track.area_px if track.started else blob.area_px
        for track, blob in zip(tracks, proposed, strict=True)
        if blob is not None
    ]
    return float(statistics.median(areas)) if areas else 0.0


class FrameSearch:
    """Blob search in one frame, for every marker at once.

    Each marker's windows (around its prediction, or around the candidates of a frame-wide
    search) are searched at full resolution, all in one pass (`WindowSearch`). A frame-wide
    search looks for candidates in every `step`-th pixel of each row and column (sampled,
    not averaged, so that marker pixels keep their colour; sampled and converted once per
    frame) and measures each in a full-resolution window around it. The step is the side of
    `smallest_px` as a square, the smallest blob a lost marker takes, so that none falls
    between the samples.
    """

    def __init__(
        self,
        frame: np.ndarray,
        index: int,
        min_area_px: int,
        search: WindowSearch,
        smallest_px: float,
    ) -> None:
        self.frame = frame
        self.index = index
        self.min_area_px = min_area_px
        self.step = max(1, math.isqrt(int(smallest_px)))
        self.size_px = (frame.shape[1], frame.shape[0])
        self.search = search
        self._coarse_hsv: np.ndarray | None = None

    def __call__(
        self, tracks: Sequence[MarkerTrack], predictions: Sequence[Prediction]
    ) -> list[list[Blob]]:
        """Each marker's blobs: around its prediction, or frame-wide when it is due (largest
        first); none for a lost marker that is not due (its prediction has gone stale)."""
        windows: list[tuple[Bounds, ColourMatch]] = []
        hued: list[bool] = []  # a lost marker chooses among its candidates by hue
        spans = []
        for track, prediction in zip(tracks, predictions, strict=True):
            start = len(windows)
            if not track.is_lost:
                windows.append((track.window(prediction, self.size_px), track.colour))
                hued.append(False)
            elif track.due_frame_wide(self.index):
                windows += [(bounds, track.colour) for bounds in self.candidates(track.colour)]
                hued += [True] * (len(windows) - start)
            spans.append((start, len(windows)))
        found = self.search(self.frame, windows, self.min_area_px, hued)
        return [merged(found[start:stop]) for start, stop in spans]

    def candidates(self, colour: ColourMatch) -> list[Bounds]:
        """Full-resolution windows around the regions of `colour` in the sampled frame, wide
        enough to hold the whole of each marker a region samples."""
        step = self.step
        if self._coarse_hsv is None:
            width, height = self.size_px[0] // step, self.size_px[1] // step
            # cropped to whole steps, pixel (i, j) of the sampled frame is the frame's
            # (step i, step j)
            cropped = self.frame[: height * step, : width * step]
            sampled = cv2.resize(cropped, (width, height), interpolation=cv2.INTER_NEAREST)
            self._coarse_hsv = hsv_from_rgb(sampled)
        mask = colour.mask(self._coarse_hsv)
        if cv2.countNonZero(mask) == 0:
            return []  # the usual case for a marker out of view, and quicker to tell
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        width, height = self.size_px
        windows = []
        for contour in contours:
            x, y, w, h = cv2.boundingRect(contour)
            left, top = step * (x - CANDIDATE_MARGIN), step * (y - CANDIDATE_MARGIN)
            right, bottom = step * (x + w + CANDIDATE_MARGIN), step * (y + h + CANDIDATE_MARGIN)
            windows.append((max(left, 0), max(top, 0), min(right, width), min(bottom, height)))
        return windows


def merged(windows: Sequence[list[Blob]]) -> list[Blob]:
    """The blobs of overlapping windows, each once (a blob within 1 px of one of an earlier
    window is the same), largest first."""
    if len(windows) == 1:
        return windows[0]  # each window's blobs come largest first
    found: list[Blob] = []
    for blobs in windows:
        found += [blob for blob in blobs if not _within_a_pixel(blob, found)]
    return sorted(found, key=lambda blob: -blob.area_px)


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
        other_colours: Sequence[tuple[int, int, int]] = (),
    ) -> PixelTracks:
        """Track every marker in every camera's video; `other_colours` are in view too."""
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
                videos[camera].frames(), markers, frame_count, label, progress, other_colours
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
        other_colours: Sequence[tuple[int, int, int]] = (),
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Track markers through frames: pixels [M, F, 2], visible [M, F], predicted [M, F];
        `other_colours` are in view too (for the white balance)."""
        filters = CameraFilters(self.settings, len(markers))
        tracks = [
            MarkerTrack(self.settings.colour_match(marker.color_rgb), self.settings, filters, i)
            for i, marker in enumerate(markers)
        ]
        outcomes: list[list[Outcome]] = []
        source = iter(frames if isinstance(frames, Sequence) else prefetched(frames))
        first = list(itertools.islice(source, self.settings.colour_frames))
        balance = self.settings.white_balance(first, markers, other_colours)
        search = WindowSearch()
        for frame_index, frame in enumerate(itertools.chain(first, source)):
            frame = balance.corrected(frame)
            smallest = self.settings.smallest_taken_px(tracks)
            frame_search = FrameSearch(
                frame, frame_index, self.settings.min_area_px, search, smallest
            )
            outcomes.append(self._track_frame(frame_search, tracks, filters))
            if progress is not None and (frame_index % 25 == 0 or frame_index == frame_count - 1):
                progress(label, frame_index + 1, frame_count)
        return track_arrays(outcomes, len(markers), frame_count)

    @staticmethod
    def _track_frame(
        search: FrameSearch, tracks: Sequence[MarkerTrack], filters: CameraFilters
    ) -> list[Outcome]:
        """One frame: each marker's (pixel, visible, predicted)."""
        predictions = filters.predict()
        found = search(tracks, predictions)
        proposed = assigned(tracks, found, predictions)
        peers = peer_area(tracks, proposed)
        outcomes, measured = [], {}
        for track, blob, prediction in zip(tracks, proposed, predictions, strict=True):
            correcting = track.started  # a marker found the first time starts its filter
            outcome = track.settle(blob, peers, prediction)
            if outcome[1] and correcting:
                measured[track.index] = outcome[0]
            outcomes.append(outcome)
        filters.update(measured)
        return outcomes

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
            check = "its colour" if len(never) == 1 else "their colours"
            where = "it is" if len(never) == 1 else "they are"
            raise TrackingError(
                f"marker {listing} never found in any of the {frames} frames of {paths}; "
                f"check {check} in scene.toml and that {where} in view"
            )


def track_arrays(
    outcomes: Sequence[Sequence[Outcome]], markers: int, frame_count: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixels [M, F, 2], visible [M, F] and predicted [M, F] from each frame's outcomes;
    frames past the outcomes are NaN and not visible."""
    pixels = np.full((markers, frame_count, 2), np.nan)
    visible = np.zeros((markers, frame_count), bool)
    predicted = np.zeros((markers, frame_count), bool)
    if outcomes:
        done = len(outcomes)
        pixels[:, :done] = np.array([[o[0] for o in frame] for frame in outcomes]).transpose(
            1, 0, 2
        )
        visible[:, :done] = np.array([[o[1] for o in frame] for frame in outcomes]).T
        predicted[:, :done] = np.array([[o[2] for o in frame] for frame in outcomes]).T
    return pixels, visible, predicted


DESCRIPTION = "colour blobs, Kalman-predicted search windows, occlusion flags"


@hookimpl
def workbench_trackers() -> list[StageImplementation]:
    return [
        StageImplementation(
            "kalman-blob", KalmanBlobTracker, DESCRIPTION, PARAMETERS, inputs=("other_colours",)
        )
    ]
