"""The object's path made ready for segmenting, rest detection, and runs of frame labels.

Shared by every segmenter here: invalid frames are interpolated, the path is smoothed, the
speeds found, rests told apart from motion (with hysteresis, so that noise-level jitter is not
motion), and runs of labels merged and turned into `Segment` records.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import cache, cached_property

import numpy as np
from scipy.ndimage import gaussian_filter1d, label, median_filter, uniform_filter1d
from scipy.spatial.transform import Rotation

from workbench.framework.stages import ParameterValue, parameters_of, setting, settings_from
from workbench.model import PosePath, Segment

CORE_FACTOR = 3.0
"""A motion must somewhere be this many times faster than the rest thresholds."""

NOISE_WINDOW_FRAMES = 7
NOISE_QUANTILE = 0.1
"""The pose noise is measured over windows this long, in the quietest of them (rests)."""

OUTLIER_WINDOW_FRAMES = 5
OUTLIER_FACTOR = 6.0
OUTLIER_FLOOR_M = 0.002
OUTLIER_FLOOR_DEG = 2.0
"""A pose this far from its running median (noise levels, plus the floor) is an outlier."""

SMOOTHING_STEP_FRAMES = 0.25
"""Step of the smoothing search (Gaussian sigma, frames)."""

FLOOR_SPEED_M_PER_S = 1e-5
FLOOR_RATE_DEG_PER_S = 1e-3
"""Noise levels of the speeds for exact poses: numerical round-off is not motion."""

EXACT_NOISE_DEG = 1e-4
"""Orientations with less measured noise are exact: they are smoothed no more than positions."""

REST, FREE, MOVING = -1, -2, -3
"""Frame labels besides a plane's index (>= 0): at rest, moving free, moving (not yet tested
against the support planes)."""


@dataclass(frozen=True)
class MotionSettings:
    """The thresholds every segmenter here shares (see docs/segmentation.md)."""

    half_size_m: np.ndarray
    smoothing_frames: float = setting(
        3.0, "frames", "most Gaussian smoothing of the path (sigma)", low=0
    )
    rest_speed_m_per_s: float = setting(
        0.007, "m/s", "least rest speed threshold, smoothing aim", above=0
    )
    rest_rate_deg_per_s: float = setting(2.0, "deg/s", "least rest turning-rate threshold", above=0)
    noise_factor: float = setting(
        5.0, "", "rest thresholds in multiples of the speed noise", above=0
    )
    min_run_frames: int = setting(5, "frames", "shorter runs join a neighbouring run", low=1)
    plane_residual_m: float = setting(
        0.003, "m", "RMS height of the lowest points above a support", above=0
    )
    tilt_tolerance_deg: float = setting(
        3.0, "deg", "tilt change allowed while sliding on a plane", above=0
    )


@dataclass
class Track:
    """A path with a pose in every frame: centre positions (N, 3) m, rotations, frame period
    (s), and the noise of the raw poses (per-axis standard deviations, m and deg)."""

    frames: np.ndarray
    positions_m: np.ndarray
    rotations: Rotation
    period_s: float
    noise_m: float
    noise_deg: float

    @cached_property
    def matrices(self) -> np.ndarray:
        """Rotation matrices (N, 3, 3), object frame to reference frame."""
        return self.rotations.as_matrix()

    def subset(self, indices: np.ndarray) -> Track:
        """The track at some of its frames."""
        return replace(
            self,
            frames=self.frames[indices],
            positions_m=self.positions_m[indices],
            rotations=self.rotations[indices],
        )


def track_from_poses(poses: PosePath) -> Track:
    """The poses with invalid frames and outliers (jumps that come straight back) bridged
    (`PosePath.filled`: minimum-jerk bridges, the ends holding the nearest kept pose)."""
    valid = poses.valid & np.isfinite(poses.positions_m).all(axis=1)
    valid &= np.isfinite(poses.quaternions_xyzw).all(axis=1)
    filled = poses.filled(valid)
    positions, rotations = filled.positions_m, Rotation.from_quat(filled.quaternions_xyzw)
    noise_m, noise_deg = _noise(positions, rotations, valid)
    kept = valid & ~_outliers(positions, rotations, noise_m, noise_deg)
    if kept.any() and not np.array_equal(kept, valid):
        filled = poses.filled(kept)
        positions, rotations = filled.positions_m, Rotation.from_quat(filled.quaternions_xyzw)
    times = poses.times_s[valid]
    period = float(np.median(np.diff(times))) if len(times) > 1 else 1.0
    return Track(poses.frames, positions, rotations, period, noise_m, noise_deg)


def _outliers(
    positions: np.ndarray, rotations: Rotation, noise_m: float, noise_deg: float
) -> np.ndarray:
    """Frames farther from the running median over `OUTLIER_WINDOW_FRAMES` than
    `OUTLIER_FACTOR` noise levels plus a floor: a smooth motion keeps to its median."""
    window = (OUTLIER_WINDOW_FRAMES, 1)
    off_m = np.linalg.norm(positions - median_filter(positions, window, mode="mirror"), axis=1)
    quaternions = _continuous(rotations.as_quat())
    median = median_filter(quaternions, window, mode="mirror")
    median /= np.linalg.norm(median, axis=1, keepdims=True)
    cosines = np.clip(np.abs(np.sum(quaternions * median, axis=1)), 0.0, 1.0)
    off_deg = np.degrees(2 * np.arccos(cosines))
    far_m = off_m > OUTLIER_FACTOR * noise_m + OUTLIER_FLOOR_M
    return far_m | (off_deg > OUTLIER_FACTOR * noise_deg + OUTLIER_FLOOR_DEG)


def smoothed(track: Track, position_frames: float, rotation_frames: float) -> Track:
    """The track with positions and orientations smoothed (Gaussian, sigmas in frames)."""
    positions, rotations = track.positions_m, track.rotations
    if position_frames > 0:
        positions = gaussian_filter1d(positions, position_frames, axis=0, mode="nearest")
    if rotation_frames > 0:
        quaternions = _continuous(rotations.as_quat())
        quaternions = gaussian_filter1d(quaternions, rotation_frames, axis=0, mode="nearest")
        rotations = Rotation.from_quat(quaternions)
    return replace(track, positions_m=positions, rotations=rotations)


def _noise(positions: np.ndarray, rotations: Rotation, valid: np.ndarray) -> tuple[float, float]:
    """Per-axis noise (m, deg) of the raw poses, from the quietest stretches of their second
    differences (where the object rests, these are noise alone): the `NOISE_QUANTILE` of
    their RMS over `NOISE_WINDOW_FRAMES` frames, divided by that of unit white noise."""
    triples = valid[:-2] & valid[1:-1] & valid[2:]
    if triples.sum() < NOISE_WINDOW_FRAMES:
        return 0.0, 0.0
    turns = (rotations[:-1].inv() * rotations[1:]).as_rotvec()
    second = [np.diff(positions, 2, axis=0), np.degrees(np.diff(turns, axis=0))]
    return tuple(_quiet_rms(values, triples) / _unit_quiet_rms() for values in second)


@cache
def _unit_quiet_rms() -> float:
    """`_quiet_rms` of the second differences of unit white noise (a fixed sample)."""
    noise = np.random.default_rng(0).normal(size=(20_000, 3))
    return _quiet_rms(np.diff(noise, 2, axis=0), np.ones(len(noise) - 2, dtype=bool))


def _quiet_rms(values: np.ndarray, usable: np.ndarray) -> float:
    """The `NOISE_QUANTILE` over windows of the per-axis RMS of `values` (N, 3) where usable."""
    weights = uniform_filter1d(usable.astype(float), NOISE_WINDOW_FRAMES)
    energy = uniform_filter1d(
        np.where(usable, np.mean(values**2, axis=1), 0.0), NOISE_WINDOW_FRAMES
    )
    full = weights > 0.5
    if not np.any(full):  # usable frames too scattered for any window: no quiet stretch
        return 0.0
    return float(np.sqrt(max(np.quantile(energy[full] / weights[full], NOISE_QUANTILE), 0.0)))


def _continuous(quaternions: np.ndarray) -> np.ndarray:
    """Flip signs so that consecutive quaternions lie in the same hemisphere."""
    flips = np.r_[False, np.sum(quaternions[1:] * quaternions[:-1], axis=1) < 0]
    return quaternions * np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)[:, None]


def speeds(track: Track) -> tuple[np.ndarray, np.ndarray]:
    """Translation speed (m/s) and rotation rate (deg/s) per frame, from the frame before
    (a frame moves when it differs from the one before; the first frame copies the second)."""
    if len(track.frames) < 2:
        return np.zeros(len(track.frames)), np.zeros(len(track.frames))
    step_m = np.linalg.norm(np.diff(track.positions_m, axis=0), axis=1)
    step_deg = np.degrees((track.rotations[:-1].inv() * track.rotations[1:]).magnitude())
    return np.r_[step_m[0], step_m] / track.period_s, np.r_[step_deg[0], step_deg] / track.period_s


@dataclass(frozen=True)
class RestLimits:
    """The smoothing chosen for a track (sigmas in frames), the rest thresholds that go with
    it, and the noise level of the smoothed speed (the ramps' floor)."""

    smoothing_frames: float
    rotation_smoothing_frames: float
    speed_m_per_s: float
    rate_deg_per_s: float
    noise_speed_m_per_s: float


def rest_limits(raw: Track, settings: MotionSettings) -> RestLimits:
    """The least smoothing (steps of `SMOOTHING_STEP_FRAMES`, up to `settings.smoothing_frames`)
    under which the speed noise times `noise_factor` is within both rest targets; noisy
    orientations get the most smoothing (their wobble while the hand hides markers is not
    white). The noise levels of speed and rate are the smoothed noise times the factor (exact
    poses: numerical floors); the rest thresholds are those levels, at least the rest targets.
    """
    steps = np.arange(
        0.0, settings.smoothing_frames + SMOOTHING_STEP_FRAMES / 2, SMOOTHING_STEP_FRAMES
    )
    gain = settings.noise_factor / raw.period_s
    for sigma in steps:
        speed = gain * _derivative_gain(sigma) * raw.noise_m
        rate = gain * _derivative_gain(sigma) * raw.noise_deg
        if speed <= settings.rest_speed_m_per_s and rate <= settings.rest_rate_deg_per_s:
            break
    turning = settings.smoothing_frames if raw.noise_deg > EXACT_NOISE_DEG else sigma
    speed = max(speed, FLOOR_SPEED_M_PER_S)
    rate = max(gain * _derivative_gain(turning) * raw.noise_deg, FLOOR_RATE_DEG_PER_S)
    return RestLimits(
        float(sigma),
        float(turning),
        max(speed, settings.rest_speed_m_per_s),
        max(rate, settings.rest_rate_deg_per_s),
        speed,
    )


def rest_mask(track: Track, limits: RestLimits) -> np.ndarray:
    """True where the object rests: below both rest thresholds, except inside a motion.

    A motion is a run of frames above either threshold that somewhere exceeds it
    `CORE_FACTOR` times (shorter excursions are noise), extended outwards over the ramps
    that lead into it: while the speed keeps falling and stays above its noise level.
    """
    speed, rate = speeds(track)
    ratio = np.maximum(speed / limits.speed_m_per_s, rate / limits.rate_deg_per_s)
    regions, count = label(ratio > 1.0)
    peaks = np.zeros(count + 1)
    np.maximum.at(peaks, regions, ratio)
    peaks[0] = 0.0
    rest = peaks[regions] < CORE_FACTOR
    return _ramps_added(rest, speed / limits.noise_speed_m_per_s)


def _ramps_added(rest: np.ndarray, ratio: np.ndarray) -> np.ndarray:
    """`rest` with each motion grown outwards while `ratio` falls and stays above 1."""
    rest = rest.copy()
    moving = ~rest
    starts = np.flatnonzero(moving & ~np.r_[False, moving[:-1]])
    ends = np.flatnonzero(moving & ~np.r_[moving[1:], False])
    for edge, step in [*((start, -1) for start in starts), *((end, 1) for end in ends)]:
        while 0 <= edge + step < len(rest) and rest[edge + step]:
            if not 1.0 < ratio[edge + step] < ratio[edge]:
                break
            edge += step
            rest[edge] = False
    return rest


def _derivative_gain(smoothing_frames: float) -> float:
    """Standard deviation of the smoothed frame-to-frame difference of unit white noise."""
    impulse = np.zeros(81)
    impulse[40] = 1.0
    if smoothing_frames > 0:
        impulse = gaussian_filter1d(impulse, smoothing_frames)
    return float(np.linalg.norm(np.diff(impulse)))


def runs(labels: np.ndarray) -> list[tuple[int, int, int]]:
    """Maximal runs of equal labels as (label, first index, last index)."""
    cuts = np.flatnonzero(np.diff(labels)) + 1
    firsts, lasts = np.r_[0, cuts], np.r_[cuts - 1, len(labels) - 1]
    return list(zip(labels[firsts].tolist(), firsts.tolist(), lasts.tolist(), strict=True))


def merge_short_runs(labels: np.ndarray, min_frames: int) -> np.ndarray:
    """Relabel runs shorter than `min_frames`, shortest first, after a neighbouring run.

    Both neighbours alike: theirs. Otherwise a motion run joins its moving neighbour and a
    rest its longer neighbour.
    """
    labels = labels.copy()
    while True:
        found = runs(labels)
        short = [i for i, (_, first, last) in enumerate(found) if last - first + 1 < min_frames]
        if len(found) < 2 or not short:
            return labels
        i = min(short, key=lambda j: found[j][2] - found[j][1])
        value, first, last = found[i]
        neighbours = [found[j] for j in (i - 1, i + 1) if 0 <= j < len(found)]
        moving = [n for n in neighbours if n[0] != REST]
        if value != REST and len(moving) == 1 and len(neighbours) == 2:
            chosen = moving[0]
        else:
            chosen = max(neighbours, key=lambda n: n[2] - n[1])
        labels[first : last + 1] = chosen[0]


def segment_from_run(
    track: Track,
    kind: str,
    first: int,
    last: int,
    plane: np.ndarray | None = None,
    residual_m: float | None = None,
) -> Segment:
    """A Segment over track indices `first`..`last` (inclusive), in the path's frame numbers."""
    return Segment(
        kind=kind,
        start=int(track.frames[first]),
        end=int(track.frames[last]),
        plane=plane,
        residual_m=residual_m,
    )


MOTION_PARAMETERS = parameters_of(MotionSettings)


def motion_settings(values: Mapping[str, ParameterValue]) -> MotionSettings:
    """MotionSettings from resolved parameter values (names as in MOTION_PARAMETERS)."""
    return settings_from(MotionSettings, values, half_size_m=np.zeros(3))
