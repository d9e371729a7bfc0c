"""Scripted motions: the carton's path with truth labels, the hand that moves it, and the
robot's calibration trajectory. Every motion is sampled smoothly (minimum jerk, no teleports).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp
from scipy.special import comb

from workbench.simulation.cell import FINGER_RADIUS_M, PALM_CENTRE_M, PUSH_GAP_M, CellRobot
from workbench.simulation.recipe import Step

UP = np.array([0.0, 0.0, 1.0])
HAND_LIFT_M = 0.08
HAND_AWAY_M = 0.3
HAND_TRANSIT_S = 1.0
BEZIER_PEAK_GAIN = 4 / 3

Grip = tuple[np.ndarray, float]
"""A hand pose (4x4, world) and its fingertip gap (m)."""


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk time scaling s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


def rest_height_m(R_world_from_object: np.ndarray, half_size_m: np.ndarray) -> float:
    """Height of the box centre above the surface it rests on, for an orientation."""
    return float(np.abs(R_world_from_object[2]) @ half_size_m)


def support_m(
    R_world_from_object: np.ndarray, half_size_m: np.ndarray, direction: np.ndarray
) -> float:
    """Extent of the box from its centre along a world direction (support function)."""
    return float(np.abs(R_world_from_object.T @ direction) @ half_size_m)


class PathError(ValueError):
    """A demonstration step cannot be carried out as written."""


@dataclass(frozen=True)
class Motion:
    """One motion of the carton: frames [start, stop] and the hand's grip on the carton."""

    start: int
    stop: int
    T_world_from_grip: np.ndarray
    T_object_from_hand: np.ndarray
    gap_m: float
    pinched: bool  # carried between thumb and index (not pushed)


@dataclass(frozen=True)
class ObjectPath:
    """The carton's world poses per frame (N, 4, 4), truth labels and its motions."""

    T_world_from_object: np.ndarray
    labels: list[str]
    motions: list[Motion]


def object_path(
    steps: tuple[Step, ...],
    start_xy_m: tuple[float, float],
    start_yaw_deg: float,
    size_m: tuple[float, float, float],
    table_top_m: float,
    fps: float,
) -> ObjectPath:
    """Sample a demonstration's steps from a start pose on the table, one pose per frame."""
    half = np.asarray(size_m) / 2
    R = Rotation.from_euler("z", start_yaw_deg, degrees=True)
    position = np.array([*start_xy_m, table_top_m + half[2]])
    poses: list[np.ndarray] = []
    labels: list[str] = []
    motions: list[Motion] = []
    for step in steps:
        if step.kind == "rest":
            poses += [_matrix(position, R)] * step.frames
            labels += ["rest"] * step.frames
            continue
        n = max(1, round(step.duration_s * fps))
        tau = np.arange(1, n + 1) / n
        if step.kind == "slide":
            sampled, grip = _slide(step, position, R, half, tau)
        else:
            sampled, grip = _carry(step, position, R, half, table_top_m, tau)
        T_world_from_hand, gap_m = grip
        T_object_from_hand = np.linalg.inv(_matrix(position, R)) @ T_world_from_hand
        kind = "constrained" if step.kind == "slide" else "unconstrained"
        start = len(poses)
        motions.append(
            Motion(
                start, start + n - 1, T_world_from_hand, T_object_from_hand, gap_m, kind != "slide"
            )
        )
        poses += sampled
        labels += [kind] * n
        position, R = sampled[-1][:3, 3], Rotation.from_matrix(sampled[-1][:3, :3])
    return ObjectPath(np.array(poses), labels, motions)


def _matrix(position_m: np.ndarray, rotation: Rotation | np.ndarray) -> np.ndarray:
    """4x4 transform from a position and a Rotation or a 3x3 matrix (columns: axes)."""
    T = np.eye(4)
    T[:3, :3] = rotation.as_matrix() if isinstance(rotation, Rotation) else rotation
    T[:3, 3] = position_m
    return T


def _slide(
    step: Step, position: np.ndarray, R: Rotation, half: np.ndarray, tau: np.ndarray
) -> tuple[list[np.ndarray], Grip]:
    """Translation on the table plus rotation about its normal; the hand pushes from behind."""
    s = minimum_jerk(tau)
    goal = np.array([*step.to_xy_m, position[2]])
    positions = position + s[:, None] * (goal - position)
    rotations = Rotation.from_euler("z", s[:, None] * step.turn_deg, degrees=True) * R
    poses = [_matrix(q, r) for q, r in zip(positions, rotations, strict=True)]
    return poses, _push_grip(position, R.as_matrix(), half, goal - position)


def _push_grip(position: np.ndarray, R: np.ndarray, half: np.ndarray, travel: np.ndarray) -> Grip:
    """Hand pose behind the carton (fingertips on its back face) and the fingertip gap."""
    forward = np.array([travel[0], travel[1], 0.0])
    if np.linalg.norm(forward) < 1e-6:
        forward = np.array([R[0, 0], R[1, 0], 0.0])
    forward /= np.linalg.norm(forward)
    tip = position - forward * (support_m(R, half, forward) + FINGER_RADIUS_M)
    frame = np.column_stack([forward, np.cross(UP, forward), UP])
    return _matrix(tip, frame), PUSH_GAP_M


def _carry(
    step: Step,
    position: np.ndarray,
    R: Rotation,
    half: np.ndarray,
    table_top_m: float,
    tau: np.ndarray,
) -> tuple[list[np.ndarray], Grip]:
    """Lift, carry past the via points, rotate while aloft, place; the hand pinches the carton.

    The path is a Bezier curve through start and goal with control points above both (4/3 of
    the lift height: without via points it peaks at the lift height) and at the via points:
    smooth, never still on the way, leaving and reaching the table vertically.
    """
    s = minimum_jerk(tau)
    R_goal = Rotation.from_euler("xyz", step.rotate_deg, degrees=True) * R
    goal = np.array([*step.to_xy_m, table_top_m + rest_height_m(R_goal.as_matrix(), half)])
    lift = UP * step.lift_m * BEZIER_PEAK_GAIN
    control = np.array([position, position + lift, *step.via_m, goal + lift, goal])
    slerp = Slerp([0.0, 1.0], Rotation.concatenate([R, R_goal]))
    rotations = slerp(minimum_jerk((s - 0.25) / 0.5))
    poses = []
    for point, rotation in zip(bezier(control, s), rotations, strict=True):
        floor = table_top_m + rest_height_m(rotation.as_matrix(), half)
        poses.append(_matrix(np.r_[point[:2], max(point[2], floor)], rotation))
    return poses, _pinch_grip(step, position, R.as_matrix(), R_goal.as_matrix(), half)


def bezier(control_m: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points (N, 3) of the Bezier curve with control points (K, 3) at parameters s in [0, 1]."""
    degree = len(control_m) - 1
    i = np.arange(degree + 1)
    basis = comb(degree, i) * s[:, None] ** i * (1 - s[:, None]) ** (degree - i)
    return basis @ control_m


def _pinch_grip(
    step: Step, position: np.ndarray, R: np.ndarray, R_goal: np.ndarray, half: np.ndarray
) -> Grip:
    """Hand pose with thumb and index on the two faces normal to the grasp axis, and the gap;
    the fingertips are `grasp_offset` forward and `grasp_height` up from the carton's centre.

    The palm sits behind the carton (against the hand's forward axis); of the two ways round,
    the one that leaves the palm higher when the carton is placed (turned to `R_goal`), or on a
    tie the one coming from -x.
    """
    pinch = R[:, step.grasp_axis]
    if abs(pinch @ UP) > 0.5:
        raise PathError("the grasp axis must be horizontal at the start of the carry")
    up = UP - (UP @ pinch) * pinch
    up /= np.linalg.norm(up)
    forward = np.cross(pinch, up)
    palm_at_goal = R_goal @ R.T @ (PALM_CENTRE_M[0] * forward + PALM_CENTRE_M[2] * up)
    palm_flipped = R_goal @ R.T @ (-PALM_CENTRE_M[0] * forward + PALM_CENTRE_M[2] * up)
    tie = abs(palm_at_goal[2] - palm_flipped[2]) < 1e-6
    if (tie and forward[0] < 0) or (not tie and palm_flipped[2] > palm_at_goal[2]):
        forward, pinch = -forward, -pinch
    centre = position + forward * step.grasp_offset_m + up * step.grasp_height_m
    frame = np.column_stack([forward, pinch, up])
    return _matrix(centre, frame), 2 * (half[step.grasp_axis] + FINGER_RADIUS_M)


def hand_path(
    path: ObjectPath, fps: float, opening_m: float = 0.0
) -> tuple[list[np.ndarray], np.ndarray]:
    """The hand's world pose and fingertip gap (m) per frame.

    While the carton moves the hand holds its grip. Around each motion it takes
    HAND_TRANSIT_S to come down from its waiting pose (raised HAND_AWAY_M) to the grip and to
    go back up; in a rest too short for both it goes straight over to the next grip. A hand
    that pinches the carton reaches and leaves with its fingers `opening_m` wider than the
    grip, closing on the carton at the end of the reach and opening at the start of the
    leave.
    """
    n = len(path.T_world_from_object)
    transit = max(2, round(HAND_TRANSIT_S * fps))
    poses: list[np.ndarray] = [np.eye(4)] * n
    gaps = np.full(n, PUSH_GAP_M)
    for motion in path.motions:
        for f in range(motion.start, motion.stop + 1):
            poses[f] = path.T_world_from_object[f] @ motion.T_object_from_hand
        gaps[motion.start : motion.stop + 1] = motion.gap_m

    def reach_gap(motion: Motion) -> float:
        return motion.gap_m + opening_m if motion.pinched else motion.gap_m

    def approach(motion: Motion) -> list[Grip]:
        return _approach(motion, reach_gap(motion))

    def retreat(motion: Motion) -> list[Grip]:
        return _retreat((poses[motion.stop], motion.gap_m), reach_gap(motion))

    first, last = path.motions[0], path.motions[-1]
    away = approach(first)[0]
    _fill(poses, gaps, [away, away], range(first.start - transit), lead=0, trail=0)
    _fill(poses, gaps, approach(first), range(max(first.start - transit, 0), first.start), 1, 1)
    for before, after in zip(path.motions, path.motions[1:], strict=False):
        frames = range(before.stop + 1, after.start)
        if len(frames) <= 2 * transit:
            keys = retreat(before)[:-1] + approach(after)[1:]
            _fill(poses, gaps, keys, frames, lead=1, trail=1)
            continue
        _fill(poses, gaps, retreat(before), frames[:transit], lead=1, trail=0)
        drift = [retreat(before)[-1], approach(after)[0]]
        _fill(poses, gaps, drift, frames[transit:-transit], lead=1, trail=0)
        _fill(poses, gaps, approach(after), frames[-transit:], lead=1, trail=1)
    leave = retreat(last)
    _fill(poses, gaps, leave, range(last.stop + 1, min(last.stop + 1 + transit, n)), 1, 0)
    _fill(poses, gaps, [leave[-1]] * 2, range(last.stop + 1 + transit, n), 0, 0)
    return poses, gaps


def _approach(motion: Motion, reach_gap_m: float) -> list[Grip]:
    """Keys from the waiting pose above a motion's grip down onto it, the fingers `reach_gap_m`
    apart until they close on the grip."""
    grip, gap = motion.T_world_from_grip, motion.gap_m
    keys = [(_lifted(grip, h), reach_gap_m) for h in (HAND_AWAY_M, HAND_LIFT_M)]
    keys.append((grip, reach_gap_m))
    return [*keys, (grip, gap)] if reach_gap_m != gap else keys


def _retreat(end: Grip, reach_gap_m: float) -> list[Grip]:
    """Keys from a grip up to the waiting pose above it, the fingers opened to `reach_gap_m`
    first."""
    pose, gap = end
    keys = [end] + ([(pose, reach_gap_m)] if reach_gap_m != gap else [])
    return keys + [(_lifted(pose, h), reach_gap_m) for h in (HAND_LIFT_M, HAND_AWAY_M)]


def _lifted(T: np.ndarray, height_m: float) -> np.ndarray:
    """A hand pose raised by `height_m` and drawn back (against its x axis) by half as much."""
    lifted = T.copy()
    lifted[:3, 3] += UP * height_m - T[:3, 0] * height_m / 2
    return lifted


def _fill(
    poses: list[np.ndarray],
    gaps: np.ndarray,
    keys: list[Grip],
    frames: range,
    lead: int,
    trail: int,
) -> None:
    """Interpolate key (pose, gap) pairs over `frames`; `lead`/`trail` frames sit on the keys
    just outside the range (1: the neighbouring frame already shows that key)."""
    total = len(frames) - 1 + lead + trail
    for k, frame in enumerate(frames):
        poses[frame], gaps[frame] = _along(keys, (k + lead) / max(total, 1))


def _along(keys: list[Grip], tau: float) -> Grip:
    """The pose and gap at `tau` in [0, 1] along key pairs, minimum jerk on each segment."""
    segments = len(keys) - 1
    i = min(int(tau * segments), segments - 1)
    s = float(minimum_jerk(np.array(tau * segments - i)))
    (A, gap_a), (B, gap_b) = keys[i], keys[i + 1]
    rotations = Rotation.from_matrix(np.stack([A[:3, :3], B[:3, :3]]))
    T = np.eye(4)
    T[:3, :3] = Slerp([0.0, 1.0], rotations)(s).as_matrix()
    T[:3, 3] = (1 - s) * A[:3, 3] + s * B[:3, 3]
    return T, (1 - s) * gap_a + s * gap_b


def grid_points_m(center_m: np.ndarray, extent_m: np.ndarray, n: int) -> np.ndarray:
    """An n x n x n grid (G, 3) around a centre, in serpentine order (short moves)."""
    axes = [c + e * np.linspace(-0.5, 0.5, n) for c, e in zip(center_m, extent_m, strict=True)]
    points = []
    for iz, z in enumerate(axes[2]):
        ys = axes[1] if iz % 2 == 0 else axes[1][::-1]
        for iy, y in enumerate(ys):
            xs = axes[0] if (iz * n + iy) % 2 == 0 else axes[0][::-1]
            points += [(x, y, z) for x in xs]
    return np.array(points)


def calibration_trajectory(
    robot: CellRobot,
    home_rad: np.ndarray,
    points_m: np.ndarray,
    R_robot_from_hand: np.ndarray,
    rest_frames: int,
    move_frames: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Commanded joint angles per frame (N, 7) visiting each grid point (robot frame) and the
    grid point index each frame rests at (-1 while moving or at home).

    Starts at home for `rest_frames` frames, then for each point: a minimum-jerk joint move
    (twice as long from home) and `rest_frames` frames at rest.
    """
    angles = [np.asarray(home_rad)] * rest_frames
    rest_index = [-1] * rest_frames
    current = np.asarray(home_rad)
    for index, point in enumerate(points_m):
        target = robot.angles_for_marker(point, R_robot_from_hand, current)
        frames = move_frames * (2 if index == 0 else 1)
        s = minimum_jerk(np.arange(1, frames + 1) / frames)
        angles += list(current + s[:-1, None] * (target - current))
        rest_index += [-1] * (frames - 1)
        angles += [target] * rest_frames
        rest_index += [index] * rest_frames
        current = target
    return np.array(angles), np.array(rest_index)
