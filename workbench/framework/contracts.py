"""The contract of each stage's output, checked before the pipeline passes it on.

One check per stage output record: each takes what the implementation returned and what the
stage knows (the recording, the markers asked for, the cameras and robots of the scene, the
segments planned for) and returns the record, or raises `MalformedOutputError` naming the
field, what was found and what was expected. Output that keeps the contract but leaves the
next stage nothing to work on (a camera that saw no marker, no frame posed) raises
`StageInputError` saying what to check. The pipeline adds the stage, the implementation and
the demonstration to either message (`StageError`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, TypeVar

import numpy as np

from workbench.errors import MalformedOutputError, StageInputError
from workbench.model import (
    Calibration,
    CameraCalibration,
    MarkerPath,
    Operation,
    PixelTracks,
    Plan,
    PosePath,
    ReplayResult,
    RobotCalibration,
    Segmentation,
    TrajectoryBundle,
)
from workbench.model.codec import Record
from workbench.scene import Recording

R = TypeVar("R", bound=Record)
UNIT_TOLERANCE = 1e-3  # quaternions and plane normals: |norm - 1| below this
RIGID_TOLERANCE = 1e-6  # a robot transform's rotation: |R^T R - I| below this
COINCIDENT_PX = 1.0  # markers found closer together than this in one frame are at one pixel


def malformed(record: str, field: str, found: str, expected: str) -> MalformedOutputError:
    """The error for a record whose `field` holds what was `found` instead of `expected`
    (`found` empty: `field` says it all)."""
    holding = f"{field} {found}" if found else field
    return MalformedOutputError(f"returned {record} with {holding}, expected {expected}")


def checked_record(value: Any, cls: type[R], what: str = "") -> R:
    """`value` as a `cls` record whose own field checks hold (a plugin may have changed its
    fields after it was made); `what` names it within a larger output."""
    if not isinstance(value, cls):
        found = "None" if value is None else _a(type(value).__name__)
        raise MalformedOutputError(
            f"returned {found}{what}, expected {_a(cls.__name__)} (see the stage's hook "
            "docstring in workbench/framework/hookspecs.py)"
        )
    try:
        return dataclasses.replace(value)  # re-runs the record's coercion and checks
    except (ValueError, TypeError) as error:
        raise MalformedOutputError(
            f"returned {_a(cls.__name__)}{what} that is invalid: {error}"
        ) from None


def _a(name: str) -> str:
    return f"an {name}" if name[0].lower() in "aeiou" else f"a {name}"


def _names(record: str, field: str, found: Sequence[str], expected: Sequence[str], of: str) -> None:
    """Refuse names other than `expected` (`of` says whose)."""
    if list(found) != list(expected):
        raise malformed(record, field, str(list(found)), f"{list(expected)} ({of}, in order)")


def _finite(record: str, field: str, values: np.ndarray, where: np.ndarray | None = None) -> None:
    """Refuse non-finite `values` [N, ...] (at the rows `where` holds, when given)."""
    values = np.asarray(values, float)
    values = values.reshape(len(values), int(np.prod(values.shape[1:])))
    rows = np.ones(len(values), bool) if where is None else np.asarray(where, bool)
    bad = np.flatnonzero(rows & ~np.all(np.isfinite(values), axis=1))
    if len(bad):
        at = "" if where is None else " at frames it marks valid"
        raise malformed(
            record,
            field,
            f"NaN or infinite{at} ({len(bad)} rows, first: row {int(bad[0])})",
            "finite values",
        )


def _unit(record: str, field: str, vectors: np.ndarray, where: np.ndarray | None = None) -> None:
    """Refuse vectors [N, k] whose norm is not 1 (at the rows `where` holds)."""
    vectors = np.asarray(vectors, float)
    rows = np.ones(len(vectors), bool) if where is None else np.asarray(where, bool)
    norms = np.linalg.norm(vectors[rows], axis=-1)
    off = np.abs(norms - 1) > UNIT_TOLERANCE
    if off.any():
        raise malformed(record, field, f"norm {float(norms[off][0]):.6g}", "unit length")


def _frames(record: str, frames: np.ndarray, count: int) -> None:
    if not np.array_equal(frames, np.arange(count)):
        found = f"{int(frames[0])}..{int(frames[-1])} ({len(frames)})" if len(frames) else "none"
        raise malformed(record, "frames", found, f"the recording's {count} frames 0..{count - 1}")


def _increasing(record: str, field: str, values: np.ndarray) -> None:
    back = np.flatnonzero(np.diff(values) < 0)
    if len(back):
        raise malformed(
            record, field, f"going back at sample {int(back[0]) + 1}", "times that never decrease"
        )


# ---- tracker -------------------------------------------------------------------------------


def check_tracks(
    tracks: Any, recording: Recording, markers: Sequence[str], fps: float
) -> PixelTracks:
    """A tracker's PixelTracks of `recording` filmed at `fps`: every camera in order, the
    `markers` asked for, every frame, finite pixels inside the image wherever a marker is
    visible or predicted; a camera that saw no marker in any frame is a StageInputError."""
    tracks = checked_record(tracks, PixelTracks)
    if tracks.fps != fps:
        raise malformed("PixelTracks", "fps", f"{tracks.fps!r}", f"the {fps!r} it was given")
    _names("PixelTracks", "camera_names", tracks.camera_names, list(recording.videos), "cameras")
    _names("PixelTracks", "marker_names", tracks.marker_names, markers, "the markers asked for")
    if tracks.frame_count != recording.frame_count:
        raise malformed(
            "PixelTracks",
            "pixels_px",
            f"{tracks.frame_count} frames",
            f"the recording's {recording.frame_count}",
        )
    if np.any(tracks.visible & tracks.predicted):
        raise malformed("PixelTracks", "visible and predicted", "both True", "at most one")
    placed = tracks.visible | tracks.predicted
    bad = np.argwhere(placed & ~np.all(np.isfinite(tracks.pixels_px), axis=-1))
    if len(bad):
        camera, marker, frame = bad[0]
        raise malformed(
            "PixelTracks",
            "pixels_px",
            f"NaN or infinite where visible or predicted ({len(bad)} pixels, first: camera "
            f"'{tracks.camera_names[camera]}', marker '{tracks.marker_names[marker]}', frame "
            f"{frame})",
            "finite pixels there",
        )
    for index, (camera, video) in enumerate(recording.videos.items()):
        _inside_image(tracks, index, camera, video.size_px)
        if not tracks.visible[index].any():
            raise StageInputError(
                f"no marker found in any of the {tracks.frame_count} frames of camera "
                f"'{camera}' ({video.path}): check the marker colours in scene.toml and the "
                f"video of camera '{camera}'"
            )
        _told_apart(tracks, index, camera)
    return tracks


def _told_apart(tracks: PixelTracks, index: int, camera: str) -> None:
    """Refuse a camera in which every frame that sees two or more markers sees them all at
    one pixel: distinct markers cannot be found at one place, and pose nothing."""
    pixels = np.where(tracks.visible[index][..., None], tracks.pixels_px[index], np.nan)
    together = tracks.visible[index].sum(axis=0) >= 2
    if not together.any():
        return
    with np.errstate(invalid="ignore"):
        spread = np.nanmax(pixels[:, together], axis=0) - np.nanmin(pixels[:, together], axis=0)
    if np.all(spread.max(axis=-1) < COINCIDENT_PX):
        frame = int(np.argmax(together))
        u, v = np.nanmean(pixels[:, frame], axis=0)
        raise StageInputError(
            f"every marker it found in camera '{camera}' is at one pixel in every frame (e.g. "
            f"({u:.1f}, {v:.1f}) in frame {frame}): distinct markers cannot be told apart "
            f"there and pose no object; check the tracker's output"
        )


def _inside_image(tracks: PixelTracks, index: int, camera: str, size_px: tuple[int, int]) -> None:
    """Refuse visible pixels outside the camera's image (origin top-left, pixel centres at
    integers)."""
    pixels = tracks.pixels_px[index][tracks.visible[index]]
    outside = np.any((pixels < -0.5) | (pixels > np.array(size_px) - 0.5), axis=-1)
    if outside.any():
        u, v = pixels[outside][0]
        width, height = size_px
        raise malformed(
            "PixelTracks",
            f"a visible pixel of camera '{camera}'",
            f"({u:.1f}, {v:.1f})",
            f"pixels inside its {width}x{height} image, origin top-left",
        )


# ---- calibrator ----------------------------------------------------------------------------


def check_calibration(
    calibration: Any, cameras: Sequence[str], robots: Sequence[str], reference: str
) -> Calibration:
    """A calibrator's Calibration: finite DLT coefficients of every camera, a rigid transform
    to the reference frame of every robot (the reference robot's the identity)."""
    calibration = checked_record(calibration, Calibration)
    if calibration.reference_robot != reference:
        raise malformed(
            "Calibration",
            "reference_robot",
            f"'{calibration.reference_robot}'",
            f"the scene's '{reference}'",
        )
    _names("Calibration", "cameras", sorted(calibration.cameras), sorted(cameras), "the cameras")
    _names("Calibration", "robots", sorted(calibration.robots), sorted(robots), "the robots")
    for camera, found in calibration.cameras.items():
        found = checked_record(found, CameraCalibration, f" for camera '{camera}'")
        _finite("Calibration", f"cameras['{camera}'].dlt", found.dlt[None])
        rank = np.linalg.matrix_rank(np.append(found.dlt, 1.0).reshape(3, 4)[:, :3])
        if rank < 3:
            raise malformed(
                "Calibration",
                f"cameras['{camera}'].dlt",
                f"a projection of rank {rank}",
                "a camera's (L1..L3, L5..L7, L9..L11 of rank 3)",
            )
    for robot, found in calibration.robots.items():
        transform = checked_record(found, RobotCalibration, f" for robot '{robot}'")
        _rigid(robot, transform.T_ref_from_robot, identity=robot == reference)
    return calibration


def _rigid(robot: str, transform: np.ndarray, identity: bool) -> None:
    field = f"robots['{robot}'].T_ref_from_robot"
    _finite("Calibration", field, transform[None])
    rotation = transform[:3, :3]
    if not np.allclose(transform[3], [0, 0, 0, 1]) or not np.allclose(
        rotation.T @ rotation, np.eye(3), atol=RIGID_TOLERANCE
    ):
        raise malformed("Calibration", field, "not a rigid transform", "a rotation and a shift")
    if identity and not np.allclose(transform, np.eye(4), atol=RIGID_TOLERANCE):
        raise malformed("Calibration", field, "not the identity", "the identity (the reference)")


# ---- reconstructor -------------------------------------------------------------------------


def check_reconstruction(
    result: Any, tracks: PixelTracks, tracker: str | None = None
) -> tuple[MarkerPath, PosePath]:
    """A reconstructor's (MarkerPath, PosePath) of `tracks` (made by the tracker named
    `tracker`, when known): every marker tracked, every frame, finite positions and unit
    quaternions where valid; no frame posed is a StageInputError."""
    if not isinstance(result, tuple | list) or len(result) != 2:
        found = f"a {type(result).__name__}" + (
            f" of {len(result)}" if isinstance(result, tuple | list) else ""
        )
        raise MalformedOutputError(f"returned {found}, expected a pair (MarkerPath, PosePath)")
    markers = checked_record(result[0], MarkerPath, " as the pair's first")
    poses = checked_record(result[1], PosePath, " as the pair's second")
    _names("MarkerPath", "marker_names", markers.marker_names, tracks.marker_names, "the tracks'")
    _frames("MarkerPath", markers.frames, tracks.frame_count)
    placed = markers.valid | markers.estimated
    _finite("MarkerPath", "positions_m", markers.positions_m.reshape(-1, 3), placed.reshape(-1))
    check_poses(poses, "PosePath")
    _frames("PosePath", poses.frames, tracks.frame_count)
    if not poses.valid.any():
        raise StageInputError(
            f"0 of {len(poses.frames)} frames posed: check the output of the tracker"
            + (f" '{tracker}'" if tracker else "")
            + " (tracks.npz: each object marker seen in two cameras or more) and the calibration"
        )
    return markers, poses


def check_poses(poses: PosePath, record: str) -> None:
    """Finite times that never decrease; finite positions and unit quaternions where valid."""
    _finite(record, "times_s", poses.times_s)
    _increasing(record, "times_s", poses.times_s)
    _finite(record, "positions_m", poses.positions_m, poses.valid)
    _finite(record, "quaternions_xyzw", poses.quaternions_xyzw, poses.valid)
    _unit(record, "quaternions_xyzw", poses.quaternions_xyzw, poses.valid)


def check_posed(poses: PosePath, source: str) -> PosePath:
    """`poses` (read from `source`) when at least one frame has a valid pose; otherwise a
    StageInputError: a stage after the reconstruction has nothing to follow."""
    if not poses.valid.any():
        raise StageInputError(
            f"{source}: no valid pose in any of its {len(poses.frames)} frames; run "
            "`workbench reconstruct RUN` again and check the tracker's output"
        )
    return poses


# ---- segmenter -----------------------------------------------------------------------------


def check_segmentation(segmentation: Any, poses: PosePath) -> Segmentation:
    """A segmenter's Segmentation of `poses`: segments that cover frames 0..F-1 in order,
    constrained ones on a finite plane with a unit normal, finite support planes."""
    segmentation = checked_record(segmentation, Segmentation)
    count = len(poses.frames)
    bounds = [(segment.start, segment.end) for segment in segmentation.segments]
    if not bounds:
        raise malformed("Segmentation", "no segments", "", f"segments covering {count} frames")
    expected_start = 0
    for index, (start, end) in enumerate(bounds):
        if start != expected_start:
            raise malformed(
                "Segmentation",
                f"segment {index}",
                f"starting at frame {start}",
                f"frame {expected_start} (segments in order, each after the one before)",
            )
        expected_start = end + 1
    if expected_start != count:
        raise malformed(
            "Segmentation",
            "its last segment",
            f"ending at frame {expected_start - 1}",
            f"the path's last frame {count - 1}",
        )
    for index, segment in enumerate(segmentation.segments):
        if segment.kind == "constrained":
            if segment.plane is None:
                raise malformed(
                    "Segmentation",
                    f"segment {index}",
                    "no plane",
                    "a constrained segment's plane [nx, ny, nz, d]",
                )
            _plane("Segmentation", f"segment {index}'s plane", segment.plane[None])
    _plane("Segmentation", "support_planes", segmentation.support_planes)
    return segmentation


def _plane(record: str, field: str, planes: np.ndarray) -> None:
    _finite(record, field, planes)
    _unit(record, f"{field} normal", planes[:, :3])


# ---- bundle selector -----------------------------------------------------------------------


def check_bundle(bundle: Any, demos: Sequence[str]) -> TrajectoryBundle:
    """A bundle selector's TrajectoryBundle: one member per demonstration, progress from 0 to
    1 that never decreases, finite positions, costs and envelope."""
    bundle = checked_record(bundle, TrajectoryBundle)
    members = [member.demo for member in bundle.members]
    _names("TrajectoryBundle", "members", sorted(members), sorted(demos), "the demonstrations")
    progress = bundle.progress
    _finite("TrajectoryBundle", "progress", progress)
    if progress.min() < 0 or progress.max() > 1 or np.any(np.diff(progress) < 0):
        raise malformed(
            "TrajectoryBundle",
            "progress",
            f"from {progress[0]:.3g} to {progress[-1]:.3g}",
            "values from 0 to 1 that never decrease",
        )
    for field in ("member_positions_m", "mean_m", "envelope_m"):
        _finite("TrajectoryBundle", field, getattr(bundle, field))
    costs = np.array([member.cost_m2 for member in bundle.members], float)
    _finite("TrajectoryBundle", "members' cost_m2", costs)
    return bundle


# ---- planner -------------------------------------------------------------------------------


def check_plan(
    plan: Any, demo: str, robots: Sequence[str], reference: str, segmentation: Segmentation
) -> Plan:
    """A planner's Plan of `demo`: at least one operation, each of a robot of the scene, on a
    segment of the demonstration (or between segments), with finite samples, unit
    quaternions, openings >= 0, and times that never decrease from one operation to the
    next."""
    for index, operation in enumerate(getattr(plan, "operations", [])):
        checked_record(operation, Operation, f" as operation {index}")  # before Plan.check
    plan = checked_record(plan, Plan)
    if plan.reference_robot != reference:
        raise malformed(
            "Plan", "reference_robot", f"'{plan.reference_robot}'", f"the scene's '{reference}'"
        )
    if plan.demo not in ("", demo):
        raise malformed("Plan", "demo", f"'{plan.demo}'", f"'{demo}', the one planned for")
    if unknown := sorted(set(plan.robots) - set(robots)):
        raise malformed("Plan", "robots", f"{unknown}", f"robots of the scene, {sorted(robots)}")
    if not plan.operations:
        raise malformed("Plan", "no operations", "", "at least one operation")
    joint_counts: dict[str, int] = {}
    last_time_s = -np.inf
    for index, operation in enumerate(plan.operations):
        _operation(operation, index, len(segmentation.segments))
        count = joint_counts.setdefault(operation.robot, operation.joint_positions_rad.shape[1])
        if operation.joint_positions_rad.shape[1] != count:
            raise malformed(
                "Plan",
                f"operation {index}'s joint_positions_rad",
                f"{operation.joint_positions_rad.shape[1]} joints",
                f"{count}, as robot '{operation.robot}' has in the operations before",
            )
        if operation.times_s[0] < last_time_s:
            raise malformed(
                "Plan",
                f"operation {index}'s times_s",
                f"starting at {operation.times_s[0]:.3f} s",
                f"no earlier than the operation before ends ({last_time_s:.3f} s)",
            )
        last_time_s = float(operation.times_s[-1])
    return plan


def _operation(operation: Operation, index: int, segments: int) -> None:
    what = f"operation {index}'s"
    if operation.segment is not None and not 0 <= operation.segment < segments:
        raise malformed(
            "Plan",
            f"{what} segment",
            str(operation.segment),
            f"None or a segment index 0..{segments - 1}",
        )
    for field in (
        "times_s",
        "positions_m",
        "quaternions_xyzw",
        "joint_positions_rad",
        "gripper_opening_m",
        "object_positions_m",
        "object_quaternions_xyzw",
    ):
        _finite("Plan", f"{what} {field}", getattr(operation, field))
    _increasing("Plan", f"{what} times_s", operation.times_s)
    _unit("Plan", f"{what} quaternions_xyzw", operation.quaternions_xyzw)
    _unit("Plan", f"{what} object_quaternions_xyzw", operation.object_quaternions_xyzw)
    if np.any(operation.gripper_opening_m < 0):
        raise malformed("Plan", f"{what} gripper_opening_m", "negative", "openings >= 0 m")


# ---- executor ------------------------------------------------------------------------------


def check_replay(result: Any, demo: str, segmentation: Segmentation) -> ReplayResult:
    """An executor's ReplayResult of `demo`: its error from the reconstructed goal, deviations
    of the demonstration's segments with finite end pose errors, shortfalls of those segments
    with a cause, a replayed path ending in a finite pose, finite
    figures, one snapshot per snapshot time."""
    result = checked_record(result, ReplayResult)
    if result.demo != demo:
        raise malformed("ReplayResult", "demo", f"'{result.demo}'", f"'{demo}', the one replayed")
    goals = [error.goal for error in result.goal_errors]
    if "reconstructed" not in goals:
        raise malformed("ReplayResult", "goal_errors", f"goals {goals}", "a 'reconstructed' goal")
    errors = [[e.position_error_m, e.orientation_error_deg] for e in result.goal_errors]
    _finite("ReplayResult", "goal_errors", np.array(errors))
    segments = len(segmentation.segments)
    for deviation in result.segment_deviations:
        if not 0 <= deviation.segment < segments:
            raise malformed(
                "ReplayResult",
                "segment_deviations",
                f"segment {deviation.segment}",
                f"segment indices 0..{segments - 1}",
            )
    ends = [[e.position_error_m, e.orientation_error_deg] for d in result.segment_deviations
            for e in d.end_errors]  # fmt: skip
    _finite("ReplayResult", "segment_deviations end_errors", np.array(ends).reshape(-1, 2))
    _check_shortfalls(result, segments)
    _finite("ReplayResult", "max_slip_m", np.array([result.max_slip_m]))
    _finite("ReplayResult", "event times", np.array([e.time_s for e in result.events]))
    path = checked_record(result.path, PosePath, " as the replayed path")
    if len(path.frames) == 0:
        raise malformed("ReplayResult", "path", "no frames", "the replayed object path")
    check_poses(path, "ReplayResult.path")
    _finite("ReplayResult.path", "its last pose", path.positions_m[-1:])
    if len(result.snapshots) != len(result.snapshot_times_s):
        raise malformed(
            "ReplayResult",
            "snapshots",
            f"{len(result.snapshots)} frames",
            f"one per snapshot time ({len(result.snapshot_times_s)})",
        )
    return result


def _check_shortfalls(result: ReplayResult, segments: int) -> None:
    """Each shortfall names a segment of the demonstration, how far (finite) and a cause."""
    for shortfall in result.shortfalls:
        if not 0 <= shortfall.segment < segments:
            raise malformed(
                "ReplayResult",
                "shortfalls",
                f"segment {shortfall.segment}",
                f"segment indices 0..{segments - 1}",
            )
        if not shortfall.cause:
            raise malformed("ReplayResult", "shortfalls", "an empty cause", "a cause")
    misses = [[s.position_error_m, s.orientation_error_deg] for s in result.shortfalls]
    _finite("ReplayResult", "shortfalls", np.array(misses).reshape(-1, 2))
