"""Reconstructor `triangulate-kabsch`: 3D markers by DLT triangulation, object pose by Kabsch.

Every marker seen by two or more cameras in a frame is triangulated by batched linear least
squares (all frames and markers at once) and carries its reprojection residual and an
uncertainty propagated from pixel noise. The object's pose per frame is the Kabsch fit of its
markers' known object-frame positions to the triangulated ones; with 4 markers, one hidden
marker leaves 3 for the fit and its position is estimated from the pose. Each pose is then
refined by the reprojection error of all its markers' pixels, those seen by one camera only
too, with a robust (soft L1) loss; a frame without a Kabsch pose gets one from the same fit,
started from the nearest posed frame, when its pixels determine all six degrees of freedom
well (enough markers and cameras, and a small covariance). Frames without a pose are left
out (pose NaN, valid 0), not interpolated.

Unsynchronised cameras: when the tracks carry their recording's start offsets per camera
(from its capture times, `timestamps.csv`) or else the calibration holds them (its quality's
extras `time_offset_frames.<camera>`, workbench.vision.sync), every camera's pixel tracks are
first interpolated to the first camera's frame instants, so that each frame pairs
observations of one instant (`sync_cameras`); an offset under `min_offset_frames` (0.1 frame,
what the estimate from the calibration motion resolves) is taken as none.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import savgol_filter
from scipy.spatial.transform import Rotation

from workbench.api import (
    Calibration,
    MarkerPath,
    Parameter,
    PixelTracks,
    PosePath,
    Progress,
    Scene,
    StageImplementation,
    hookimpl,
)
from workbench.geometry import kabsch
from workbench.vision import dlt
from workbench.vision.sync import offsets_from_extras, tracks_at_instants

WORKBENCH_HOOK_API = 1
MIN_POSE_MARKERS = 3  # a pose from pixels needs three markers seen
MIN_POSE_PIXELS = 5  # ... and five pixels of them over all cameras
MAX_CONDITION = 1e15  # an information matrix worse conditioned is singular


def smooth_valid_runs(values: np.ndarray, valid: np.ndarray, window: int) -> np.ndarray:
    """Savitzky-Golay filter (local quadratic, `window` frames, made odd) over each run of
    valid frames of values [F, ...]: rests and steady motion pass unchanged, noise is averaged;
    runs shorter than the window are left as they are, and nothing crosses a gap."""
    if window < 3:
        return values
    window += 1 - window % 2
    smoothed = values.copy()
    edges = np.flatnonzero(np.diff(np.r_[0, valid.astype(int), 0]))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if stop - start >= window:
            smoothed[start:stop] = savgol_filter(values[start:stop], window, 2, axis=0)
    return smoothed


class TriangulateKabsch:
    """The `triangulate-kabsch` reconstructor."""

    def __init__(
        self,
        pixel_sigma_px: float,
        max_residual_px: float,
        min_markers: int,
        smoothing_frames: int,
        refine_pose: bool,
        robust_scale_px: float,
        max_pose_sigma_deg: float,
        max_pose_sigma_mm: float,
        outlier_px: float,
        sync_cameras: bool,
        min_offset_frames: float,
        rest_px: float,
        min_rest_frames: int,
    ) -> None:
        self.pixel_sigma_px = pixel_sigma_px
        self.max_residual_px = max_residual_px
        self.min_markers = max(3, min_markers)
        self.smoothing_frames = smoothing_frames
        self.refine_pose = refine_pose
        self.robust_scale_px = robust_scale_px
        self.max_pose_sigma_deg = max_pose_sigma_deg
        self.max_pose_sigma_mm = max_pose_sigma_mm
        self.outlier_px = outlier_px
        self.sync_cameras = sync_cameras
        self.min_offset_frames = min_offset_frames
        self.rest_px = rest_px
        self.min_rest_frames = min_rest_frames

    def reconstruct(
        self, tracks: PixelTracks, calibration: Calibration, scene: Scene, progress: Progress
    ) -> tuple[MarkerPath, PosePath]:
        """Marker positions and object poses of one recording, reference robot frame."""
        progress("reconstructing", 0, 2)
        dlts = calibration.dlts(tracks.camera_names)
        lenses = calibration.distortions(tracks.camera_names)  # the DLTs map undistorted pixels
        tracks = dataclasses.replace(
            tracks, pixels_px=dlt.undistorted_all(dlts, lenses, tracks.pixels_px)
        )
        if self.sync_cameras:
            tracks = at_common_instants(tracks, calibration.quality.extras, self.min_offset_frames)
        seen = tracks.visible
        tracks = self._smoothed(tracks, [marker.name for marker in scene.object.markers])
        points = dlt.points_from_pixels(dlts, tracks.pixels_px, seen)  # [M, F, 3]
        residual = dlt.reprojection_residuals(dlts, points, tracks.pixels_px, seen)
        valid = np.all(np.isfinite(points), axis=-1) & (residual <= self.max_residual_px)
        points[~valid] = np.nan
        residual[~valid] = np.nan
        covariance = dlt.triangulation_covariance(dlts, points, seen, self.pixel_sigma_px)
        sigma = np.where(valid, np.sqrt(np.trace(covariance, axis1=-2, axis2=-1)), np.nan)
        progress("reconstructing", 1, 2)
        poses, estimated_points = self._poses(tracks, dlts, scene, points, valid)
        estimated = ~valid & np.all(np.isfinite(estimated_points), axis=-1)
        points = np.where(estimated[..., None], estimated_points, points)
        frames = np.arange(tracks.frame_count)
        markers = MarkerPath(
            tracks.marker_names,
            frames,
            points.transpose(1, 0, 2),
            residual.T,
            valid.T,
            sigma.T,
            estimated.T,
        )
        progress("reconstructing", 2, 2)
        return markers, poses

    def _smoothed(self, tracks: PixelTracks, names: list[str]) -> PixelTracks:
        """The tracks with each camera's pixels of the markers `names` (the object's: the
        hand's move too fast for it) smoothed over their runs of visible frames
        (`smoothing_frames`; unchanged when off)."""
        if self.smoothing_frames < 3:
            return tracks
        pixels = tracks.pixels_px.copy()
        smoothed = [index for index, name in enumerate(tracks.marker_names) if name in names]
        for camera, marker in itertools.product(range(len(pixels)), smoothed):
            pixels[camera, marker] = smooth_valid_runs(
                pixels[camera, marker], tracks.visible[camera, marker], self.smoothing_frames
            )
        return dataclasses.replace(tracks, pixels_px=pixels)

    def _poses(
        self,
        tracks: PixelTracks,
        dlts: np.ndarray,
        scene: Scene,
        points: np.ndarray,
        valid: np.ndarray,
    ) -> tuple[PosePath, np.ndarray]:
        """Object poses, and every tracked object marker placed by its frame's pose."""
        layout = {marker.name: marker.position_m for marker in scene.object.markers}
        rows = [i for i, name in enumerate(tracks.marker_names) if name in layout]
        model = np.array([layout[tracks.marker_names[i]] for i in rows])  # [K, 3]
        observed = np.nan_to_num(points[rows]).transpose(1, 0, 2)  # [F, K, 3]
        weights = valid[rows].T.astype(float)  # [F, K]
        found = weights.sum(axis=1) >= self.min_markers
        frame_count = tracks.frame_count
        rotation = np.tile(np.eye(3), (frame_count, 1, 1))
        translation = np.full((frame_count, 3), np.nan)
        if found.any():
            rotation[found], translation[found] = kabsch(
                np.broadcast_to(model, observed[found].shape), observed[found], weights[found]
            )
        if self.refine_pose:
            found = self._refine(tracks, dlts, rows, model, rotation, translation, found)
            found = self._pool_rests(tracks, dlts, rows, model, rotation, translation, found)
        quaternions = Rotation.from_matrix(rotation).as_quat()
        quaternions[~found] = np.nan
        translation[~found] = np.nan
        frames = np.arange(frame_count)
        poses = PosePath(frames, frames / tracks.fps, translation, quaternions, found)
        placed = np.full(points.shape, np.nan)
        placed[rows] = (np.einsum("fij,kj->fki", rotation, model) + translation[:, None]).transpose(
            1, 0, 2
        )
        return poses, placed

    def _refine(
        self,
        tracks: PixelTracks,
        dlts: np.ndarray,
        rows: list[int],
        model: np.ndarray,
        rotation: np.ndarray,
        translation: np.ndarray,
        found: np.ndarray,
    ) -> np.ndarray:
        """Refine every pose (in place) by the reprojection error of all its markers' pixels,
        those seen by one camera too; a frame without a Kabsch pose starts from the nearest
        frame with a pose (a Kabsch pose, or one found so before it). Returns which frames have
        a pose that the pixels determine well and whose reprojection RMS is acceptable."""
        seen = tracks.visible[:, rows]  # [C, K, F]
        pixels = tracks.pixels_px[:, rows]  # [C, K, F, 2]
        accepted = np.zeros_like(found)
        following = next_posed_frames(found)
        last = None
        for frame in range(tracks.frame_count):
            cameras, markers = np.nonzero(seen[:, :, frame])
            seeds = [seed for seed in (last, following[frame]) if seed is not None]
            if not seeds:
                continue
            seed = min(seeds, key=lambda candidate: abs(candidate - frame))
            start = np.r_[Rotation.from_matrix(rotation[seed]).as_rotvec(), translation[seed]]
            fitted = self._accepted_fit(
                dlts, model, cameras, markers, pixels[cameras, markers, frame], start
            )
            if fitted is not None:
                rotation[frame] = Rotation.from_rotvec(fitted[:3]).as_matrix()
                translation[frame] = fitted[3:]
                accepted[frame] = True
                last = frame
        return accepted

    def _pool_rests(
        self,
        tracks: PixelTracks,
        dlts: np.ndarray,
        rows: list[int],
        model: np.ndarray,
        rotation: np.ndarray,
        translation: np.ndarray,
        found: np.ndarray,
    ) -> np.ndarray:
        """Give the frames of a rest (`rest_frames`) without a pose of their own one pose
        (in place), fitted to the pixels of all the rest's frames together, started from the
        nearest posed frame: a resting object's frames are views of one pose, and their
        pixels fix it together where each frame's alone leave it loose. Returns which frames
        have a pose."""
        seen, pixels = tracks.visible[:, rows], tracks.pixels_px[:, rows]
        found = found.copy()
        for start, stop in rest_frames(pixels, seen, self.rest_px, self.min_rest_frames):
            if found[start:stop].all() or not found.any():
                continue
            posed = np.flatnonzero(found)
            seed = posed[np.argmin(np.abs(posed - (start + stop - 1) / 2))]
            cameras, markers, frames = np.nonzero(seen[:, :, start:stop])
            fitted = self._accepted_fit(
                dlts,
                model,
                cameras,
                markers,
                pixels[cameras, markers, frames + start],
                np.r_[Rotation.from_matrix(rotation[seed]).as_rotvec(), translation[seed]],
            )
            if fitted is not None:
                unposed = np.flatnonzero(~found[start:stop]) + start
                rotation[unposed] = Rotation.from_rotvec(fitted[:3]).as_matrix()
                translation[unposed] = fitted[3:]
                found[unposed] = True
        return found

    def _accepted_fit(
        self,
        dlts: np.ndarray,
        model: np.ndarray,
        cameras: np.ndarray,
        markers: np.ndarray,
        pixels: np.ndarray,
        start: np.ndarray,
    ) -> np.ndarray | None:
        """The pose fitted to the pixels [N, 2] of (`cameras`, `markers`) [N], or None when
        they cannot fix it, it reprojects worse than `max_residual_px` or they leave it loose
        (`_determined`)."""
        if not enough_pixels(cameras, markers):
            return None
        fitted, rms, kept = self._fit_pixels(dlts, model, cameras, markers, pixels, start)
        if rms > self.max_residual_px or not self._determined(
            dlts[cameras[kept]], model[markers[kept]], fitted
        ):
            return None
        return fitted

    def _fit_pixels(
        self,
        dlts: np.ndarray,
        model: np.ndarray,
        cameras: np.ndarray,
        markers: np.ndarray,
        pixels: np.ndarray,
        start: np.ndarray,
    ) -> tuple[np.ndarray, float, np.ndarray]:
        """`pose_from_pixels` on the pixels [N, 2] of (`cameras`, `markers`) [N], leaving out
        the worst pixel and fitting again while it is more than `outlier_px` off and the rest
        still fix the pose: a marker partly hidden has its centroid pulled aside. Returns the
        pose, its RMS error and the indices [N'] of the pixels kept."""
        kept = np.arange(len(cameras))
        while True:
            fitted, errors = pose_from_pixels(
                dlts[cameras[kept]], model[markers[kept]], pixels[kept], start, self.robust_scale_px
            )
            worst = int(np.argmax(errors))
            rest = np.delete(kept, worst)
            off = self.outlier_px > 0 and errors[worst] > self.outlier_px
            if not off or not enough_pixels(cameras[rest], markers[rest]):
                return fitted, float(np.sqrt(np.mean(errors**2))), kept
            kept, start = rest, fitted

    def _determined(self, dlts: np.ndarray, model: np.ndarray, pose: np.ndarray) -> bool:
        """Whether pixels of `pixel_sigma_px` noise leave the pose's orientation and position
        within `max_pose_sigma_deg` and `max_pose_sigma_mm` (one standard deviation)."""
        covariance = pose_covariance(dlts, model, pose, self.pixel_sigma_px)
        sigma_deg = np.degrees(np.sqrt(np.trace(covariance[:3, :3])))
        sigma_mm = 1000 * np.sqrt(np.trace(covariance[3:, 3:]))
        return bool(sigma_deg <= self.max_pose_sigma_deg and sigma_mm <= self.max_pose_sigma_mm)


def at_common_instants(
    tracks: PixelTracks, extras: dict[str, float], min_offset_frames: float = 0.0
) -> PixelTracks:
    """The tracks with every camera's pixels interpolated to the first camera's frame
    instants by the cameras' start offsets: the recording's own (its capture times), else the
    calibration's (`extras`; unchanged without either), offsets under `min_offset_frames`
    taken as none: a pixel is visible where both frames around its instant saw the marker."""
    if tracks.start_offsets_frames is not None:
        offsets = np.array(tracks.start_offsets_frames, float)
    else:
        offsets = offsets_from_extras(extras, tracks.camera_names)
    offsets -= offsets[0]
    offsets[np.abs(offsets) < min_offset_frames] = 0.0
    if not offsets.any():
        return tracks
    pixels, visible = tracks.pixels_px.copy(), tracks.visible.copy()
    for camera, offset in enumerate(offsets):
        moved, seen = tracks_at_instants(
            pixels[camera].transpose(1, 0, 2), visible[camera].T, float(offset)
        )
        pixels[camera], visible[camera] = moved.transpose(1, 0, 2), seen.T
    pixels[~visible & ~tracks.predicted] = np.nan
    return dataclasses.replace(tracks, pixels_px=pixels, visible=visible)


def next_posed_frames(found: np.ndarray) -> list[int | None]:
    """For each frame, the first frame at or after it where `found` holds (None if none)."""
    following: list[int | None] = []
    upcoming = None
    for frame in range(len(found) - 1, -1, -1):
        upcoming = frame if found[frame] else upcoming
        following.append(upcoming)
    return following[::-1]


def enough_pixels(cameras: np.ndarray, markers: np.ndarray) -> bool:
    """Whether pixels ([N] camera and marker of each; of one frame or of several views of one
    pose) can fix a pose: MIN_POSE_MARKERS markers and MIN_POSE_PIXELS views of a marker by a
    camera in all, and two cameras that each see two markers or more (so that no camera's
    orientation rests on its perspective of a small layout)."""
    views = np.unique(np.stack([cameras, markers], axis=1), axis=0)
    per_camera = np.bincount(views[:, 0]) if len(views) else np.zeros(0, int)
    return (
        len(views) >= MIN_POSE_PIXELS
        and len(np.unique(markers)) >= MIN_POSE_MARKERS
        and np.sum(per_camera >= 2) >= 2
    )


def rest_frames(
    pixels: np.ndarray, seen: np.ndarray, tolerance_px: float, min_frames: int
) -> list[tuple[int, int]]:
    """The rests in pixels [C, K, F, 2] seen [C, K, F], as frame ranges (start, stop): runs of
    `min_frames` or more in which every pixel seen stays within `tolerance_px` of where its
    marker was first seen in the run, by every camera (each frame seeing something)."""
    frame_count = seen.shape[2]
    rests, start = [], 0
    while start < frame_count:
        stop, anchor = start, np.full((*pixels.shape[:2], 2), np.nan)
        while stop < frame_count and seen[:, :, stop].any():
            here = np.where(seen[:, :, stop, None], pixels[:, :, stop], np.nan)
            offsets = np.linalg.norm(here - anchor, axis=-1)
            if np.any(offsets[np.isfinite(offsets)] > tolerance_px):
                break
            anchor = np.where(np.isnan(anchor), here, anchor)
            stop += 1
        if stop - start >= min_frames:
            rests.append((start, stop))
        start = max(stop, start + 1)
    return rests


def pose_covariance(
    dlts: np.ndarray, model: np.ndarray, pose: np.ndarray, pixel_sigma_px: float
) -> np.ndarray:
    """Covariance [6, 6] of a pose fitted to pixels [N] of isotropic noise (px) in cameras
    `dlts` [N, 11]: a small rotation (rad, reference axes, about the object's origin), then
    the translation (m). Infinite where the pixels leave some motion (nearly) free."""
    offsets = Rotation.from_rotvec(pose[:3]).apply(model)  # [N, 3]
    jacobian = dlt.pixel_jacobians(dlts, offsets + pose[3:])  # [N, 2, 3]
    turned = np.cross(offsets[:, None, :], jacobian)  # d pixel / d rotation: -J [o]x
    information = np.concatenate([turned, jacobian], axis=2).reshape(-1, 6)
    information = information.T @ information
    if np.linalg.cond(information) > MAX_CONDITION:
        return np.full((6, 6), np.inf)
    return pixel_sigma_px**2 * np.linalg.inv(information)


def pose_from_pixels(
    dlts: np.ndarray,
    model: np.ndarray,
    pixels: np.ndarray,
    start: np.ndarray,
    robust_scale_px: float = 0.0,
) -> tuple[np.ndarray, float]:
    """The pose (rotation vector, translation) putting object-frame points `model` [N, 3]
    onto their pixels [N, 2] in cameras `dlts` [N, 11]; returns it and each pixel's error
    [N] (px).

    With `robust_scale_px` > 0 the loss is soft L1 at that scale: a pixel farther off than
    that (a marker partly hidden, its centroid pulled aside) pulls less than its square.
    """
    matrices = np.stack([dlt.matrix_from_dlt(coefficients) for coefficients in dlts])

    def residuals(pose: np.ndarray) -> np.ndarray:
        points = Rotation.from_rotvec(pose[:3]).apply(model) + pose[3:]
        homogeneous = np.einsum("nij,nj->ni", matrices[:, :, :3], points) + matrices[:, :, 3]
        return (homogeneous[:, :2] / homogeneous[:, 2:] - pixels).ravel()

    if robust_scale_px > 0:
        solution = least_squares(
            residuals, start, loss="soft_l1", f_scale=robust_scale_px, x_scale="jac"
        )
    else:
        solution = least_squares(residuals, start, method="lm", x_scale="jac")
    return solution.x, np.linalg.norm(solution.fun.reshape(-1, 2), axis=1)


PARAMETERS = (
    Parameter(
        "pixel_sigma_px", 0.3, "px", "pixel noise assumed for the uncertainty estimate", above=0
    ),
    Parameter(
        "max_residual_px", 3.0, "px", "a point reprojecting worse than this is left out", above=0
    ),
    Parameter("min_markers", 3, "", "fewest triangulated markers for an object pose (>= 3)", low=3),
    Parameter(
        "smoothing_frames",
        7,
        "frames",
        "Savitzky-Golay window on object marker pixels (0: off)",
        low=0,
    ),
    Parameter("refine_pose", True, "", "refine each pose by the reprojection error of all pixels"),
    Parameter(
        "robust_scale_px", 0.5, "px", "soft-L1 scale of the pose refinement (0: squares)", low=0
    ),
    Parameter(
        "max_pose_sigma_deg",
        5.0,
        "deg",
        "a pose less determined by its pixels is left out",
        above=0,
    ),
    Parameter(
        "max_pose_sigma_mm", 5.0, "mm", "a pose less determined by its pixels is left out", above=0
    ),
    Parameter(
        "outlier_px", 0.8, "px", "a pixel farther off a refined pose is left out (0: off)", low=0
    ),
    Parameter(
        "rest_px",
        1.0,
        "px",
        "frames whose markers all stay this near are views of one resting pose",
        above=0,
    ),
    Parameter(
        "min_rest_frames",
        3,
        "frames",
        "fewest frames of a rest whose pixels are pooled for a pose of their frames",
        low=2,
    ),
    Parameter(
        "sync_cameras",
        True,
        "",
        "pair the cameras' pixels at common instants by the calibration's start offsets",
    ),
    Parameter(
        "min_offset_frames",
        0.1,
        "frames",
        "a smaller start offset is taken as none (the accuracy of one from the grid motion)",
        low=0,
    ),
)


DESCRIPTION = "batched DLT triangulation, Kabsch object pose, occluded markers estimated"


@hookimpl
def workbench_reconstructors() -> list[StageImplementation]:
    return [StageImplementation("triangulate-kabsch", TriangulateKabsch, DESCRIPTION, PARAMETERS)]
