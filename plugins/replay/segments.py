"""Per-segment figures of a replay: how the carton followed each demonstrated segment
(position and orientation), where each segment left it, and the segments whose end pose the
physics did not reach, with the cause as far as the replay knows it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.geometry import matrix_from_pose, rotation_angle_deg, tilt_deg
from workbench.model import (
    GoalError,
    Operation,
    Plan,
    PosePath,
    ReplayEvent,
    Segment,
    SegmentDeviation,
    Shortfall,
)
from workbench.model.replay import pose_at_time

# A carton resting on a face stands within a degree or two of upright; one whose up axis ends
# this far from the demonstrated one rests on an edge or on another face: it toppled.
TOPPLE_TILT_DEG = 20.0
# Slip in the grasp worth naming as a cause: the report's slip tolerance (the shipped scenes
# slip under 1 mm).
SLIP_CAUSE_M = 0.002
# A push has lost contact once the carton moves less than STILL_M for the rest of the push, at
# least LOST_S of it, while the plan still moves it by more than the position tolerance. LOST_S
# is well past the push feedback's lead (feedback_lead_s, 0.3 s) and its reaction (a look every
# 1/30 s, correcting 0.4 of the error): a carton steered ahead of the plan finishes early by
# about the lead, and is not lost.
STILL_M = 0.001
LOST_S = 1.0


def segment_deviation(
    index: int,
    segment: Segment,
    poses: PosePath,
    path: PosePath,
    plan: Plan,
    seen: PosePath | None = None,
) -> SegmentDeviation:
    """How the replayed path `path` followed segment `index` of the demonstrated `poses`.

    Each demonstrated pose of the segment is matched with the replayed sample nearest in
    position while the segment's operations ran: the distance and the angle between the two
    orientations give the deviations. The end pose is taken when the next segment's first
    operation starts (the pose the segment left the carton in), else at the end of the replay,
    from `seen`: the replayed path in the frame the demonstration was reconstructed in (`path`
    itself when not given).
    """
    ops = [op for op in plan.operations if op.segment == index]
    rows = np.arange(segment.start, segment.end + 1)
    rows = rows[poses.valid[rows]]
    during = np.zeros(len(path.times_s), bool)
    for op in ops:
        during |= (path.times_s >= op.times_s[0]) & (path.times_s <= op.times_s[-1])
    if len(rows) == 0 or not during.any():
        return SegmentDeviation(index, segment.kind, math.nan, math.nan)
    demonstrated = matrix_from_pose(poses.positions_m[rows], poses.quaternions_xyzw[rows])
    replayed = path.matrices()[during]
    gaps = np.linalg.norm(demonstrated[:, None, :3, 3] - replayed[None, :, :3, 3], axis=2)
    nearest = gaps.argmin(axis=1)
    distances = gaps[np.arange(len(rows)), nearest]
    angles = rotation_angle_deg(demonstrated[:, :3, :3], replayed[nearest, :3, :3])
    end_s = _end_time_s(index, ops, plan, path)
    reached = pose_at_time(path if seen is None else seen, end_s)
    end = GoalError.between("reconstructed", reached, demonstrated[-1])
    return SegmentDeviation(
        index,
        segment.kind,
        float(distances.mean()),
        float(distances.max()),
        float(angles.mean()),
        float(angles.max()),
        end_frame=int(poses.frames[rows[-1]]),
        end_time_s=end_s,
        end_errors=[end],
    )


def _end_time_s(index: int, ops: list[Operation], plan: Plan, path: PosePath) -> float:
    """When segment `index` has left the carton where it leaves it: the start of the first
    operation of a later segment (not before the segment's own operations end), else the end
    of the replay."""
    later = [
        op.times_s[0] for op in plan.operations if op.segment is not None and op.segment > index
    ]
    if not later:
        return float(path.times_s[-1])
    return float(max(min(later), max(op.times_s[-1] for op in ops)))


@dataclass(frozen=True)
class Trace:
    """What a replay recorded, from which the shortfalls' causes are read: the plan, the
    demonstrated poses, the replayed path (in the frame the demonstration was reconstructed
    in), the events and the largest slip per carried segment."""

    plan: Plan
    poses: PosePath
    path: PosePath
    events: list[ReplayEvent]
    slips_m: dict[int, float]


def shortfalls_of(
    deviations: list[SegmentDeviation],
    segments: list[Segment],
    trace: Trace,
    tolerance_m: float,
    tolerance_deg: float,
) -> list[Shortfall]:
    """The segments whose replayed end pose missed the demonstrated one by more than the
    tolerances, each with the causes the replay recorded."""
    found = []
    for deviation in deviations:
        end = deviation.end_error("reconstructed")
        if end is None or (
            end.position_error_m <= tolerance_m and end.orientation_error_deg <= tolerance_deg
        ):
            continue
        ops = [op for op in trace.plan.operations if op.segment == deviation.segment]
        toppled = _toppled(deviation, trace)
        causes = [
            *toppled,
            *_events_during(trace.events, ops[0].times_s[0], deviation.end_time_s),
            *_slipped(trace.slips_m.get(deviation.segment, 0.0)),
            *(
                cause
                for op in ops
                if op.kind == "push" and end.position_error_m > tolerance_m
                for cause in _lost_push(op, trace.path, tolerance_m)
            ),
        ]
        cause = "; ".join(causes) or "no cause recorded"
        if end.orientation_error_deg > tolerance_deg and not toppled:  # a turn means little then
            cause += f" ({_turns(segments[deviation.segment], ops[0], deviation, trace)})"
        found.append(
            Shortfall(
                deviation.segment,
                deviation.kind,
                end.position_error_m,
                end.orientation_error_deg,
                cause,
            )
        )
    return found


def _yaw_deg(T_start: np.ndarray, T_end: np.ndarray) -> float:
    """The turn (degrees, counter-clockwise positive) about the reference frame's vertical
    from one pose to another."""
    turn = Rotation.from_matrix(T_end[:3, :3] @ T_start[:3, :3].T).as_rotvec()
    return float(np.degrees(turn[2]))


def _turns(segment: Segment, first: Operation, deviation: SegmentDeviation, trace: Trace) -> str:
    """How far the carton turned about the vertical over the segment, replayed and shown."""
    rows = np.arange(segment.start, segment.end + 1)
    rows = rows[trace.poses.valid[rows]]
    shown = matrix_from_pose(trace.poses.positions_m[rows], trace.poses.quaternions_xyzw[rows])
    replayed = [pose_at_time(trace.path, t) for t in (first.times_s[0], deviation.end_time_s)]
    return (
        f"the carton turned {_yaw_deg(*replayed):.1f} deg about the vertical, "
        f"the demonstration {_yaw_deg(shown[0], shown[-1]):.1f} deg"
    )


def _toppled(deviation: SegmentDeviation, trace: Trace) -> list[str]:
    """The carton toppled: its up axis (the world's vertical seen in the carton's frame) ends
    more than TOPPLE_TILT_DEG from the demonstrated one."""
    poses = trace.poses
    row = int(np.flatnonzero(poses.frames == deviation.end_frame)[0])
    demonstrated = matrix_from_pose(poses.positions_m[row], poses.quaternions_xyzw[row])
    replayed = pose_at_time(trace.path, deviation.end_time_s)
    tilt = tilt_deg(demonstrated[:3, :3], replayed[:3, :3])
    if tilt <= TOPPLE_TILT_DEG:
        return []
    return [f"the carton toppled (its up axis ends {tilt:.0f} deg from the demonstrated one)"]


def _events_during(events: list[ReplayEvent], first_s: float, last_s: float) -> list[str]:
    """The events the replay recorded while the segment's operations ran (a carry's contact
    lost, a joint limit reached: out of reach, a robot striking the table)."""
    return [
        f"{event.kind} ({event.robot}: {event.detail}) at {event.time_s:.1f} s"
        for event in events
        if first_s <= event.time_s <= last_s
    ]


def _slipped(slip_m: float) -> list[str]:
    if slip_m <= SLIP_CAUSE_M:
        return []
    return [f"the carton slipped {1000 * slip_m:.1f} mm in the grasp"]


def _lost_push(op: Operation, path: PosePath, tolerance_m: float) -> list[str]:
    """The push lost contact: from some time of its push phase on, at least LOST_S before its
    end, the carton moved less than STILL_M while the plan still moved it by more than
    `tolerance_m` (asked only of a segment that ended short in position)."""
    pushing = np.array(op.phases) == "push"
    if not pushing.any():
        return []
    times_s, planned = op.times_s[pushing], op.object_positions_m[pushing]
    window = (path.times_s >= times_s[0]) & (path.times_s <= times_s[-1])
    looks = window & (path.times_s <= times_s[-1] - LOST_S)
    for time_s, position in zip(path.times_s[looks], path.positions_m[looks], strict=True):
        later = path.positions_m[window & (path.times_s >= time_s)]
        still = np.linalg.norm(later - position, axis=1).max() < STILL_M
        ahead = planned[times_s >= time_s]
        moving = len(ahead) and np.linalg.norm(ahead - ahead[0], axis=1).max() > tolerance_m
        if still and moving:
            return [f"the push lost contact at {time_s:.1f} s ({op.robot}: {op.description})"]
    return []
