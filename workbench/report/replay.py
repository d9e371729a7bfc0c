"""Replay figures: the replayed object path over the demonstrated one, the replay's rendered
snapshots, its figures as a table, and two runs' replays compared."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from workbench.grading.metrics import (
    TOLERANCES,
    events_text,
    goal_error,
    replay_passes,
    shortfalls_text,
    withheld,
)
from workbench.model import GoalError, PosePath, ReplayResult, Segmentation, SegmentDeviation
from workbench.report.drawing import (
    KIND_COLOURS,
    OTHER_KIND_COLOUR,
    Picture,
    image_axes,
    kind_label,
    png,
    segment_points,
    valid_positions,
)
from workbench.report.plan import plan_duration_s
from workbench.report.runs import ReplayFrames, RunView


def _deviation_labels(
    axes: Any, replay: ReplayResult, poses: PosePath, segmentation: Segmentation | None
) -> None:
    """The moving segments coloured by kind, labelled with their mean / largest deviation
    (position, orientation)."""
    segments = segmentation.segments if segmentation is not None else []
    shown: set[str] = set()
    for deviation in replay.segment_deviations:
        if deviation.segment >= len(segments):
            continue
        points = segment_points(poses, segments[deviation.segment])
        if len(points) == 0:
            continue
        axes.plot(
            *points[:, :2].T,
            color=KIND_COLOURS.get(deviation.kind, OTHER_KIND_COLOUR),
            linewidth=4,
            alpha=0.6,
            label=kind_label(deviation.kind, shown),
        )
        axes.annotate(
            f"{deviation.segment}: {1000 * deviation.mean_m:.1f} / {1000 * deviation.max_m:.1f} mm"
            f", {deviation.mean_deg:.1f} / {deviation.max_deg:.1f} deg",
            points[len(points) // 2, :2],
            xytext=(8, 8),
            textcoords="offset points",
            fontsize=7,
            arrowprops={"arrowstyle": "-", "linewidth": 0.5},
        )


def replay_top_view(
    replay: ReplayResult, poses: PosePath, segmentation: Segmentation | None, title: str
) -> Figure:
    """Top view of the replayed object path (black) over the demonstrated one (grey), the
    moving segments coloured by kind and labelled with their mean / largest deviation."""
    figure, axes = plt.subplots(figsize=(5.5, 4.4))
    demonstrated = valid_positions(poses)
    axes.plot(*demonstrated[:, :2].T, color="#cccccc", linewidth=4, label="demonstrated")
    _deviation_labels(axes, replay, poses, segmentation)
    replayed = valid_positions(replay.path)
    axes.plot(*replayed[:, :2].T, color="black", linewidth=1, label="replayed")
    for path, marker, label in (
        (demonstrated, "x", "demonstrated end"),
        (replayed, "o", "replayed end"),
    ):
        last = path[np.all(np.isfinite(path), axis=-1)][-1:]
        axes.plot(*last[:, :2].T, marker, color="black", markersize=6, label=label)
    axes.set_aspect("equal", adjustable="datalim")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_title(f"{title}\nsegment: mean / largest deviation", fontsize=9)
    axes.legend(fontsize=7)
    return figure


def snapshot_mosaic(frames: np.ndarray, columns: int, gap_px: int = 6) -> np.ndarray:
    """The frames [K, H, W, 3] tiled row by row, `columns` wide, white between them."""
    count, height, width = frames.shape[:3]
    rows = math.ceil(count / columns)
    mosaic = np.full(
        (rows * (height + gap_px) - gap_px, columns * (width + gap_px) - gap_px, 3),
        255,
        dtype=frames.dtype,
    )
    for index, image in enumerate(frames):
        top, left = (index // columns) * (height + gap_px), (index % columns) * (width + gap_px)
        mosaic[top : top + height, left : left + width] = image
    return mosaic


def replay_snapshots(frames: ReplayFrames, title: str, columns: int = 4) -> Figure:
    """The replay's rendered snapshots in a grid (one image: cheap to draw), each labelled
    with its time."""
    columns = min(columns, len(frames.frames))
    height, width = frames.frames.shape[1:3]
    mosaic = snapshot_mosaic(frames.frames, columns)
    figure, axes = image_axes(mosaic, title, width_in=2.4 * columns)
    for index, time_s in enumerate(frames.times_s):
        top, left = (index // columns) * (height + 6), (index % columns) * (width + 6)
        axes.text(left + 4, top + 4, f"{time_s:.1f} s", fontsize=8, va="top",
                  bbox={"facecolor": "white", "alpha": 0.7, "linewidth": 0})  # fmt: skip
    return figure


def replay_pictures(view: RunView, demo: str) -> list[Picture]:
    """The replayed object path against the demonstrated one, and the replay's snapshots."""
    replay, pictures = view.replays[demo], []
    if demo in view.poses:
        figure = replay_top_view(
            replay, view.poses[demo], view.segmentations.get(demo), f"{demo}: replayed object path"
        )
        pictures.append((png(figure), f"figure: replay path ({demo})"))
    frames = view.replay_frames.get(demo)
    if frames is not None and len(frames.frames):
        figure = replay_snapshots(frames, f"{demo}: replay snapshots")
        pictures.append((png(figure), f"figure: replay snapshots ({demo})"))
    return pictures


def _segment_rows(deviation: SegmentDeviation) -> list[tuple[str, str]]:
    """A segment's path deviation (position, orientation) and its end pose errors."""
    name = f"segment {deviation.segment} ({deviation.kind})"
    return [
        (
            f"{name} path deviation mean / largest (mm)",
            f"{1000 * deviation.mean_m:.2f} / {1000 * deviation.max_m:.2f}",
        ),
        (
            f"{name} orientation deviation mean / largest (deg)",
            f"{deviation.mean_deg:.2f} / {deviation.max_deg:.2f}",
        ),
        *(
            (f"{name} end pose error vs {error.goal} (mm / deg)", _goal_text(error))
            for error in deviation.end_errors
        ),
    ]


def replay_rows(replay: ReplayResult) -> list[dict[str, str]]:
    """The replay's figures: goal errors, deviations and end pose errors per segment, the
    segments short of their demonstrated end pose, slip, events, feedback, uncalibrated error
    (values as text: one column of mixed kinds)."""
    rows = []
    for error in replay.goal_errors:
        rows += [
            (f"final position error vs {error.goal} goal (mm)", 1000 * error.position_error_m),
            (f"final orientation error vs {error.goal} goal (deg)", error.orientation_error_deg),
        ]
    rows += [row for d in replay.segment_deviations for row in _segment_rows(d)]
    rows += [
        ("segments short of their demonstrated end pose", shortfalls_text(replay) or "none"),
        ("largest slip while held (mm)", 1000 * replay.max_slip_m),
        ("events", events_text(replay) or "none"),
        ("feedback used", str(replay.feedback_used)),
        ("uncalibrated error (mm)", 1000 * replay.uncalibrated_error_m),
    ]
    return [
        {"figure": name, "value": f"{value:.2f}" if isinstance(value, float) else value}
        for name, value in rows
    ]


def _goal_text(goal: GoalError | None) -> str:
    if goal is None:
        return ""
    return f"{1000 * goal.position_error_m:.2f} / {goal.orientation_error_deg:.2f}"


def _comparison_row(demo: str, label: str, view: RunView) -> dict[str, Any]:
    replay, plan = view.replays.get(demo), view.plans.get(demo)
    row = {
        "demo": demo,
        "run": label,
        "planner": view.record.get("stages", {}).get("planner", {}).get("name", ""),
        "vs true goal (mm / deg)": "",
        "vs reconstructed goal (mm / deg)": "",
        "mean path deviation, worst segment (mm)": "",
        "largest slip (mm)": "",
        "plan duration (s)": "" if plan is None else f"{plan_duration_s(plan):.2f}",
        "result": "no replay",
    }
    if replay is None:
        return row
    deviations = [1000 * d.mean_m for d in replay.segment_deviations]
    graded = row | {
        "vs true goal (mm / deg)": _goal_text(goal_error(replay, "truth")),
        "vs reconstructed goal (mm / deg)": _goal_text(goal_error(replay, "reconstructed")),
        "mean path deviation, worst segment (mm)": f"{max(deviations):.2f}" if deviations else "",
        "largest slip (mm)": f"{1000 * replay.max_slip_m:.2f}",
        "result": "pass" if replay_passes(replay) else "FAIL",
    }
    return withheld([graded], view, "executor", demo)[0]


def comparison_rows(runs: Mapping[str, RunView]) -> list[dict[str, Any]]:
    """Per demonstration, a row per run (by label): its planner (run.json), the final error
    against the true and the reconstructed goal, the worst segment's mean path deviation, the
    largest slip, the plan's duration, and pass or FAIL of the final error against the
    tolerances (the true goal when known, else the reconstructed one; neither where a file
    the replay rests on is missing or unreadable)."""
    demos = dict.fromkeys(demo for view in runs.values() for demo in view.demos)
    return [_comparison_row(demo, label, view) for demo in demos for label, view in runs.items()]


def comparison_intro(view: RunView, other: RunView) -> str:
    """What the comparison table shows, with the tolerances it grades against."""
    return (
        f"This run `{view.root}` and the compared run `{other.root}`, per demonstration: the "
        "final error (position / orientation) against the true and the reconstructed goal, "
        "the largest of the segments' mean path deviations, the largest slip, the plan's "
        "duration, and the final error against the demonstrated goal graded against "
        f"{TOLERANCES['replay_position_mm']} mm and {TOLERANCES['replay_orientation_deg']} degrees."
    )
