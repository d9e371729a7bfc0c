"""Unsynchronised cameras: each camera's start offset, from timestamps or from the motion.

Convention: camera c's frame k is captured at (k + offset_c) / fps on the first camera's
clock, offsets in frames (fractions of a frame too), the first camera's 0. A camera's pixel
at the first camera's frame k is then its own track at k - offset_c (`tracks_at_instants`).

Without timestamps the offsets come from the calibration motion (`offset_from_motion`): the
hand marker rests at each grid point and moves between them, and each camera sees the same
moves. In every camera's pixel track the marker's speed (px per frame, between frames k and
k + 1, at k + 1/2) is cut into moves (runs of speed above a fifth of its 90th percentile
and above 1 px per frame); each move's rise and fall through 25, 50 and 75 % of its peak
speed are its events, placed between frames by linear interpolation. Pixel speeds differ
between cameras by their perspective, not their timing, so each move is measured against its
own peak. The moves are paired between the cameras at the whole-frame shift that pairs the
most of them, and the offset is the median, over the paired events, of the difference of their
instants. The grid's moves repeat at nearly one period, so a shift by whole periods pairs
about as many moves as the true one (one more or less where a camera's view of the motion
begins or ends): of the shifts pairing the most moves or one fewer, the one nearest 0 is
taken, or its neighbour if that pairs more (taking the first of the most from -30 up put a
synchronised pair of cameras 18 frames apart).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from workbench.vision.blobs import ColourMatch, find_blobs, hsv_from_rgb
from workbench.vision.video import VideoSource

if TYPE_CHECKING:
    from workbench.scene.recordings import Recording

LEVELS = (0.25, 0.5, 0.75)  # fractions of a move's peak speed whose crossings are its events
MOVE_THRESHOLD = 0.2  # a move: speed above this fraction of the 90th percentile of speeds
MIN_MOVE_SPEED_PX = 1.0  # ... and above this (px per frame): pixel noise of a still marker
MIN_MOVE_SAMPLES = 3
MAX_SHIFT_FRAMES = 30  # the whole-frame shifts searched when pairing moves
PAIRING_TOLERANCE_FRAMES = 1.5
PERIOD_EDGE_MOVES = 1  # moves a shift may pair fewer than the most and still be taken
EXTRAS_PREFIX = "time_offset_frames."
STATIC_SAMPLES = 40  # frames looked at to tell a still blob of the marker's colour
STATIC_PX = 3.0


@dataclass(frozen=True)
class OffsetEstimate:
    """A camera's start offset after another's (frames), the spread of its paired events
    (median absolute deviation, frames) and how many moves were paired."""

    offset_frames: float
    spread_frames: float
    moves: int


def offsets_from_times(times_s: Mapping[str, np.ndarray], fps: float) -> dict[str, float]:
    """Start offsets (frames) after the first camera of per-frame capture times (s) by
    camera: the median over frames of the difference of their times."""
    cameras = list(times_s)
    first = np.asarray(times_s[cameras[0]], float)
    return {
        camera: float(np.median(np.asarray(times_s[camera], float) - first) * fps)
        for camera in cameras
    }


def marker_speeds(pixels_px: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """Speed [F - 1] (px per frame) between frames k and k + 1 of a pixel track [F, 2] (NaN
    where either frame lacks the marker)."""
    speeds = np.linalg.norm(np.diff(pixels_px, axis=0), axis=1)
    return np.where(visible[1:] & visible[:-1], speeds, np.nan)


def motion_events(speeds: np.ndarray) -> list[tuple[float, np.ndarray]]:
    """The moves of a speed track: (centre, event instants [2 x len(LEVELS)]) each, instants in
    frames (a speed sample k lies at k + 1/2); moves touching a gap or an end are left out."""
    finite = np.isfinite(speeds)
    if finite.sum() < MIN_MOVE_SAMPLES:
        return []
    threshold = max(MOVE_THRESHOLD * np.nanpercentile(speeds, 90), MIN_MOVE_SPEED_PX)
    moving = np.r_[False, np.where(finite, speeds > threshold, False), False].astype(int)
    edges = np.flatnonzero(np.diff(moving))
    moves = []
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if stop - start < MIN_MOVE_SAMPLES:
            continue
        peak = start + int(np.argmax(speeds[start:stop]))
        instants = [_crossing(speeds, peak, level * speeds[peak], -1) for level in LEVELS]
        instants += [_crossing(speeds, peak, level * speeds[peak], 1) for level in LEVELS]
        if all(instant is not None for instant in instants):
            moves.append((float(np.mean(instants)), np.array(instants)))
    return moves


def _crossing(speeds: np.ndarray, peak: int, level: float, step: int) -> float | None:
    """The instant (frames) the speed falls through `level` going from the peak by `step`
    (-1 back, 1 on), linear between samples; None at a gap or an end."""
    index = peak
    while 0 <= index + step < len(speeds) and speeds[index + step] >= level:
        index += step
    after = index + step
    if not 0 <= after < len(speeds) or not np.isfinite(speeds[after]):
        return None
    weight = (speeds[index] - level) / (speeds[index] - speeds[after])
    return float(index + step * weight + 0.5)


def offset_from_motion(
    first: Sequence[tuple[float, np.ndarray]], other: Sequence[tuple[float, np.ndarray]]
) -> OffsetEstimate | None:
    """The start offset (frames) of a camera whose moves are `other` after the one whose
    moves are `first` (`motion_events`); None when no moves pair."""
    if not first or not other:
        return None
    centres_first = np.array([centre for centre, _ in first])
    centres_other = np.array([centre for centre, _ in other])
    shifts = sorted(range(-MAX_SHIFT_FRAMES, MAX_SHIFT_FRAMES + 1), key=abs)
    paired = {shift: _pairs(centres_first, centres_other + shift) for shift in shifts}
    most = max(len(pairs) for pairs in paired.values())
    if most == 0:
        return None
    near = next(shift for shift in shifts if len(paired[shift]) >= most - PERIOD_EDGE_MOVES)
    around = [shift for shift in shifts if abs(shift - near) <= 1]  # the same alignment
    best = paired[max(around, key=lambda shift: len(paired[shift]))]
    differences = np.concatenate([first[i][1] - other[j][1] for i, j in best])
    offset = float(np.median(differences))
    spread = float(np.median(np.abs(differences - offset)))
    return OffsetEstimate(offset, spread, len(best))


def _pairs(centres_a: np.ndarray, centres_b: np.ndarray) -> list[tuple[int, int]]:
    """Index pairs (a, b) of centres within PAIRING_TOLERANCE_FRAMES, each the other's
    nearest."""
    distance = np.abs(centres_a[:, None] - centres_b[None, :])
    nearest_b = np.argmin(distance, axis=1)
    nearest_a = np.argmin(distance, axis=0)
    return [
        (a, int(b))
        for a, b in enumerate(nearest_b)
        if nearest_a[b] == a and distance[a, b] <= PAIRING_TOLERANCE_FRAMES
    ]


def offsets_from_tracks(
    cameras: Sequence[str], pixels_px: np.ndarray, visible: np.ndarray
) -> dict[str, OffsetEstimate | None]:
    """Each camera's start offset after the first from one moving marker's tracks
    [C, F, 2] (visible [C, F]): the calibration motion's rests and moves."""
    events = [
        motion_events(marker_speeds(pixels, seen))
        for pixels, seen in zip(pixels_px, visible, strict=True)
    ]
    return {
        camera: offset_from_motion(events[0], moves)
        for camera, moves in zip(cameras, events, strict=True)
    }


def marker_track(video: VideoSource, colour: ColourMatch, min_area_px: int) -> np.ndarray:
    """One camera's track [F, 2] of the calibration marker in every frame (NaN where none):
    of the blobs of its colour that do not stay put (another robot's marker, at one pixel in
    most frames), the one nearest the last found (the largest at first)."""
    found = [
        np.array(
            [[blob.u, blob.v] for blob in find_blobs(hsv_from_rgb(image), colour, min_area_px)]
        ).reshape(-1, 2)
        for image in video.frames()
    ]
    sample = [centres for centres in found[:: max(1, len(found) // STATIC_SAMPLES)] if len(centres)]

    def still(centre: np.ndarray) -> bool:
        near = sum(np.min(np.linalg.norm(c - centre, axis=1)) < STATIC_PX for c in sample)
        return near > len(sample) / 2

    pixels = np.full((len(found), 2), np.nan)
    last = None
    for frame, centres in enumerate(found):
        moving = [centre for centre in centres if not still(centre)]
        if not moving:
            continue
        distance = [0.0 if last is None else np.linalg.norm(c - last) for c in moving]
        pixels[frame] = last = moving[int(np.argmin(distance))]
    return pixels


def offsets_of_recording(
    recording: Recording, colour: ColourMatch, fps: float, min_area_px: int = 3
) -> dict[str, float]:
    """Each camera's start offset (frames) after the first in a calibration recording: from
    its timestamps when it has them, else from the marker's motion (0 for a camera whose
    moves do not pair)."""
    if recording.frame_times_s is not None:
        return offsets_from_times(recording.frame_times_s, fps)
    cameras = list(recording.videos)
    pixels = np.stack([marker_track(recording.videos[c], colour, min_area_px) for c in cameras])
    found = offsets_from_tracks(cameras, pixels, np.all(np.isfinite(pixels), axis=-1))
    return {camera: 0.0 if f is None else f.offset_frames for camera, f in found.items()}


def offsets_to_extras(offsets_frames: Mapping[str, float]) -> dict[str, float]:
    """The calibration quality's extras holding start offsets (frames), by camera."""
    return {EXTRAS_PREFIX + camera: round(float(v), 4) for camera, v in offsets_frames.items()}


def offsets_from_extras(extras: Mapping[str, float], cameras: Sequence[str]) -> np.ndarray:
    """Start offsets [C] (frames) of the cameras from a calibration's extras (0 if absent)."""
    return np.array([float(extras.get(EXTRAS_PREFIX + camera, 0.0)) for camera in cameras])


def tracks_at_instants(
    pixels_px: np.ndarray, visible: np.ndarray, offset_frames: float
) -> tuple[np.ndarray, np.ndarray]:
    """A camera's track [F, ..., 2] (visible [F, ...]) resampled at the first camera's frame
    instants: frame k taken at k - offset, linear between the two frames around it; not
    visible where either of them is not, or outside the recording."""
    if offset_frames == 0:
        return pixels_px, visible
    count = len(pixels_px)
    at = np.arange(count) - offset_frames
    before = np.clip(np.floor(at).astype(int), 0, count - 2)
    weight = (at - before).reshape(-1, *([1] * (pixels_px.ndim - 1)))
    pixels = (1 - weight) * pixels_px[before] + weight * pixels_px[before + 1]
    inside = (at >= 0) & (at <= count - 1)
    seen = visible[before] & visible[before + 1] & inside.reshape(-1, *([1] * (visible.ndim - 1)))
    return pixels, seen
