"""The world a replay is simulated in, and a replay graded against the scene's truth/.

The pipeline builds the executor's `World` here (where the carton truly starts: from
truth/<demo>/poses.csv when the scene has it, otherwise from the reconstruction) and, after
the replay, adds its errors from the true goal and from the true pose at each segment's end. No
stage reads truth/ itself. Only
truth/<demo>/poses.csv is needed: a scene whose truth/ lacks the other files still runs.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from workbench.geometry import matrix_from_pose
from workbench.grading.truth import load_true_poses
from workbench.model import GoalError, PosePath, ReplayResult, SegmentDeviation, World
from workbench.model.replay import pose_at_time


def world_of(scene_root: Path, demo: str, poses: PosePath) -> World:
    """The world to replay a demonstration in: the carton at its true start when the scene
    has truth/<demo>/poses.csv, else at the first valid reconstructed pose (`poses`)."""
    truth = load_true_poses(scene_root, demo)
    if truth is None:
        return World.starting_at(poses, "reconstruction")
    return World.starting_at(truth, "truth")


def goal_error(goal: str, replayed: PosePath, target: PosePath) -> GoalError:
    """How far the replayed path's last pose ended from the target's last valid pose."""
    T_final = matrix_from_pose(replayed.positions_m[-1], replayed.quaternions_xyzw[-1])
    return GoalError.of_final(goal, T_final, target)


def segment_graded(
    deviation: SegmentDeviation, replayed: PosePath, truth: PosePath
) -> SegmentDeviation:
    """The segment's deviation with its end pose error against the true pose at its end frame
    ("truth") added after the others; unchanged when it has no end pose or truth lacks that
    frame."""
    rows = np.flatnonzero((truth.frames == deviation.end_frame) & truth.valid)
    if deviation.end_error("reconstructed") is None or len(rows) == 0:
        return deviation
    T_true = matrix_from_pose(truth.positions_m[rows[0]], truth.quaternions_xyzw[rows[0]])
    reached = pose_at_time(replayed, deviation.end_time_s)
    errors = [error for error in deviation.end_errors if error.goal != "truth"]
    return dataclasses.replace(
        deviation, end_errors=[*errors, GoalError.between("truth", reached, T_true)]
    )


def graded_against_truth(result: ReplayResult, scene_root: Path) -> ReplayResult:
    """The replay with its errors from the true goal and from the true pose at each segment's
    end ("truth") added after the others, when the scene has truth/<demo>/poses.csv;
    unchanged otherwise."""
    truth = load_true_poses(scene_root, result.demo)
    if truth is None:
        return result
    errors = [error for error in result.goal_errors if error.goal != "truth"]
    return dataclasses.replace(
        result,
        goal_errors=[*errors, goal_error("truth", result.path, truth)],
        segment_deviations=[
            segment_graded(deviation, result.path, truth) for deviation in result.segment_deviations
        ],
    )
