"""Pushes: a constrained segment pushed along the table in one stroke per contact its motion
calls for, on a face or cradled on a corner between the fingertips. See docs/planning.md."""

from __future__ import annotations

from collections.abc import Iterator
from functools import partial
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.errors import PlanningError
from workbench.geometry import transform_from_rotation_translation
from workbench.robotics.arm import Arm
from workbench.robotics.legs import Attempt, Leg, check_ends, durations
from workbench.robotics.poses import thinned

if TYPE_CHECKING:
    from workbench.robotics.planbuilder import PlanBuilder

RESTING_TILT_DEG = 20.0
"""A pushed object's face normal is at most this far from the support plane's: on a face."""

Stroke = tuple[int, int, list[np.ndarray]]
"""The first and last waypoint of a stroke and the face normals (object frame) it pushes on."""


def push(builder: PlanBuilder, index: int, path: np.ndarray) -> None:
    """Push the object along `path` (object poses [K, 4, 4]) in one stroke per contact the
    motion calls for."""
    up = path[0, :3, :3].T @ builder.plane[:3]
    tilt_deg = float(np.degrees(np.arccos(np.clip(np.max(np.abs(up)), -1.0, 1.0))))
    if tilt_deg > RESTING_TILT_DEG:
        raise PlanningError(
            f"segment {index} (constrained): the object starts {tilt_deg:.0f} deg from resting "
            "on a face, and a push slides it on one; check the segmentation and the "
            "reconstruction of this stretch (poses filled across frames without a pose?)"
        )
    strokes = push_strokes(builder, path, up)
    for number, (first, last, normals) in enumerate(strokes, start=1):
        label = f"push stroke {number} of {len(strokes)}" if len(strokes) > 1 else "push"
        attempts = _stroke_attempts(builder, path[first : last + 1], normals, up, label)
        failures: list[str] = []
        if not builder.emit_first(attempts, "push", index, failures):
            raise PlanningError(
                f"segment {index} (constrained), {label}: no robot can push the object along "
                "it; tried:\n  " + "\n  ".join(failures)
            )


def _stroke_attempts(
    builder: PlanBuilder, path: np.ndarray, normals: list[np.ndarray], up: np.ndarray, label: str
) -> Iterator[Attempt]:
    """Every arm, lean and finger order a stroke may be pushed with, in the order tried."""
    s = builder.settings
    for arm in builder.arm_order():
        for lean_deg in (s.push_tilt_deg, s.push_tilt_deg + 15.0):
            contact, pusher, away = pusher_pose(builder, normals, up, lean_deg)
            turned = pusher @ np.diag([-1.0, -1.0, 1.0, 1.0])  # the fingers swapped
            for side, fingers in (("", pusher), (", fingers swapped", turned)):
                yield Attempt(
                    f"robot '{arm.name}', lean {lean_deg:g} deg{side}",
                    f"{label} {contact}, leaning {lean_deg:g} deg{side}",
                    partial(_checked_push_leg, builder, arm, fingers, away, path),
                )


def _checked_push_leg(
    builder: PlanBuilder, arm: Arm, pusher: np.ndarray, away: np.ndarray, path: np.ndarray
) -> Leg:
    check_ends(arm, _at_push_height(builder, arm, path @ pusher), builder.settings.push_opening_m)
    return push_leg(builder, arm, pusher, away, path)


def push_strokes(builder: PlanBuilder, path: np.ndarray, up: np.ndarray) -> list[Stroke]:
    """The path cut where the contact it needs changes: (first, last, face normals) per
    stroke. A step is pushed on a side face when it runs within `face_push_max_deg` of
    the face's inward normal, else on the corner of the two faces most behind it; strokes
    shorter than `min_stroke_m` join the one before."""
    s = builder.settings
    kept = thinned(path, s.step_m, 360.0)
    motion = _motion_directions(path[kept], up)
    sides = [
        sign * np.eye(3)[axis] for axis in range(3) if abs(up[axis]) < 0.5 for sign in (1.0, -1.0)
    ]
    strokes: list[Stroke] = []
    for step, direction in enumerate(motion):
        normals = sorted(sides, key=lambda normal: normal @ direction)[:2]
        off_normal = np.degrees(np.arccos(np.clip(-(normals[0] @ direction), -1.0, 1.0)))
        normals = normals[:1] if off_normal <= s.face_push_max_deg else normals
        first, last = int(kept[step]), int(kept[step + 1])
        if strokes and (
            _same_faces(strokes[-1][2], normals) or _length(path, strokes[-1]) < s.min_stroke_m
        ):
            strokes[-1] = (strokes[-1][0], last, strokes[-1][2])
        else:
            strokes.append((first, last, normals))
    if len(strokes) > 1 and _length(path, strokes[-1]) < s.min_stroke_m:
        strokes[-2:] = [(strokes[-2][0], strokes[-1][1], strokes[-2][2])]
    return strokes


def pusher_pose(
    builder: PlanBuilder, normals: list[np.ndarray], up: np.ndarray, lean_deg: float
) -> tuple[str, np.ndarray, np.ndarray]:
    """How to push on a face (one normal) or a corner (two): a description,
    T_object_from_tool, and the direction (object frame) in which the fingers back away.

    On a face the fingertips push flat, square to it. On a corner they cradle it between
    them, square to the corner's bisector: a V contact pushes along any direction between
    its two faces' normals. The gripper leans into the push by `lean_deg`, so that the
    fingertips touch low down, before the wider palm could touch the top edge.
    """
    s = builder.settings
    into = -sum(normals) / np.linalg.norm(sum(normals))
    names = " and ".join(_face_name(n) for n in normals)
    contact = f"on the {names} face" if len(normals) == 1 else f"on the corner of the {names} faces"
    lateral = np.cross(-up, into)
    rotation = (
        np.column_stack([into, lateral, -up])
        @ Rotation.from_euler("y", lean_deg, degrees=True).as_matrix()
    )
    corners = builder.arms[0].gripper.points(s.push_opening_m) @ rotation.T
    reach = np.max(corners @ into) + s.push_gap_m
    half = builder.size_m / 2
    corner = sum(normal * (half @ np.abs(normal)) for normal in normals)
    # Back off from the corner until each fingertip's inner front edge lies outside the
    # box: on the outer side of one of the two faces.
    back = max(
        min(reach - tip * (lateral @ n) / max(-(into @ n), 1e-6) for n in normals)
        for tip in (0.5 * s.push_opening_m, -0.5 * s.push_opening_m)
    )
    lowest = s.limits.table_margin_m + 0.002
    height = lowest - np.min(corners @ up) - half @ np.abs(up)
    position = corner - into * back + up * height
    return contact, transform_from_rotation_translation(rotation, position), -into


def push_leg(
    builder: PlanBuilder, arm: Arm, pusher: np.ndarray, away: np.ndarray, path: np.ndarray
) -> Leg:
    """Come down behind the object, push it along `path`, back away."""
    s = builder.settings
    o = s.push_opening_m
    kept = thinned(path, s.step_m / 2, s.step_deg / 2)
    tools = _at_push_height(builder, arm, path[kept] @ pusher)
    back = np.eye(4)  # the pusher moved away from the object, in the object frame
    back[:3, 3] = away * s.push_approach_m
    ends = np.stack([path[0], path[-1]]) @ back @ pusher
    before, after = _at_push_height(builder, arm, ends)
    samples = builder.transit_to(arm, before, o, path[0])
    builder.straight(samples, "approach", tools[0], o, o, s.push_speed_m_s)
    samples.phase = "push"
    timing = durations(tools, s.push_speed_m_s, s.turn_speed_deg_s)
    samples.add(tools[1:], o, o, timing[1:], path[kept][1:])
    samples.phase = "settle"
    samples.hold(o, o, s.push_settle_s)
    builder.straight(samples, "retreat", after, o, o, s.push_speed_m_s)
    return builder.solve(arm, samples)


def _at_push_height(builder: PlanBuilder, arm: Arm, tools: np.ndarray) -> np.ndarray:
    """Pusher poses moved along the table normal so that the gripper's lowest point is
    2 mm above the table margin, whatever tilt the estimated object poses have."""
    s = builder.settings
    lowest = np.array([arm.table_clearance_m(tool, s.push_opening_m) for tool in tools])
    moved = tools.copy()
    wanted = s.limits.table_margin_m + 0.002
    moved[:, :3, 3] += np.outer(wanted - lowest, builder.plane[:3])
    return moved


def _motion_directions(path: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Unit directions [K - 1, 3] of the object's steps along the table, each in the object
    frame at its start."""
    steps = np.diff(path[:, :3, 3], axis=0)
    motion = np.einsum("kji,kj->ki", path[:-1, :3, :3], steps)
    motion -= np.outer(motion @ up, up)
    return motion / np.maximum(np.linalg.norm(motion, axis=1), 1e-12)[:, None]


def _length(path: np.ndarray, stroke: Stroke) -> float:
    """How far the object moves over a stroke (straight line)."""
    return float(np.linalg.norm(path[stroke[1], :3, 3] - path[stroke[0], :3, 3]))


def _same_faces(first: list[np.ndarray], second: list[np.ndarray]) -> bool:
    return len(first) == len(second) and all(
        any(np.array_equal(a, b) for b in second) for a in first
    )


def _face_name(normal: np.ndarray) -> str:
    axis = int(np.argmax(np.abs(normal)))
    return ("+" if normal[axis] > 0 else "-") + "xyz"[axis]
