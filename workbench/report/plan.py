"""Plan figures: each robot's operations over time, and their tool paths in 3D."""

from __future__ import annotations

from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from workbench.geometry import transform_points
from workbench.model import Calibration, Plan, PosePath
from workbench.report.drawing import (
    Picture,
    axes_3d,
    equal_aspect,
    kind_label,
    png,
    valid_positions,
)
from workbench.report.runs import RunView

OPERATION_COLOURS = {
    "push": "#1f77b4",
    "pick_place": "#ff7f0e",
    "transit": "#8c8c8c",
    "regrasp": "#2ca02c",
    "handover": "#9467bd",
}
OTHER_OPERATION_COLOUR = "#17becf"


def operation_colour(kind: str) -> str:
    """The colour of an operation kind (one colour for kinds a third-party planner adds)."""
    return OPERATION_COLOURS.get(kind, OTHER_OPERATION_COLOUR)


def plan_duration_s(plan: Plan) -> float:
    """When the plan's last operation ends (s)."""
    return max(float(op.times_s[-1]) for op in plan.operations)


def plan_timeline(plan: Plan, title: str) -> Figure:
    """Each robot's operations as bars from start to end time, coloured by kind."""
    figure, axes = plt.subplots(figsize=(7.2, 0.5 * len(plan.robots) + 1.2))
    duration_s = plan_duration_s(plan)
    shown: set[str] = set()
    for op in plan.operations:
        lane = plan.robots.index(op.robot)
        start, end = float(op.times_s[0]), float(op.times_s[-1])
        axes.barh(
            lane,
            end - start,
            left=start,
            height=0.6,
            color=operation_colour(op.kind),
            edgecolor="black",
            linewidth=0.5,
            label=kind_label(op.kind, shown),
        )
        if end - start > 0.1 * duration_s:
            axes.text((start + end) / 2, lane, op.kind, ha="center", va="center", fontsize=7)
    axes.set_yticks(range(len(plan.robots)), plan.robots)
    axes.set_ylim(len(plan.robots) - 0.4, -0.6)
    axes.set_xlabel("time (s)")
    axes.set_title(title, fontsize=9)
    axes.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    figure.subplots_adjust(right=0.8)  # the legend beside the axes, inside the figure
    return figure


def tool_paths_3d(
    plan: Plan, calibration: Calibration, poses: PosePath | None, title: str
) -> Figure:
    """Every operation's tool path in the reference frame (each robot's positions mapped by
    its T_ref_from_robot), coloured by kind, over the demonstrated object path (dashed)."""
    figure, axes = axes_3d(title)
    everything = []
    if poses is not None:
        demonstrated = valid_positions(poses)
        axes.plot(*demonstrated.T, "k--", linewidth=1, label="object, demonstrated")
        everything.append(demonstrated)
    shown: set[str] = set()
    for op in plan.operations:
        points = transform_points(calibration.robots[op.robot].T_ref_from_robot, op.positions_m)
        axes.plot(
            *points.T,
            color=operation_colour(op.kind),
            linewidth=1.8,
            label=kind_label(op.kind, shown),
        )
        everything.append(points)
    equal_aspect(axes, np.concatenate(everything))
    axes.legend(fontsize=7)
    return figure


def plan_pictures(view: RunView, demo: str) -> list[Picture]:
    """The plan's timeline per robot and, with the robot frames, its tool paths in 3D."""
    plan = view.plans[demo]
    pictures = [(png(plan_timeline(plan, f"{demo}: plan")), f"figure: plan timeline ({demo})")]
    if view.calibration is not None:
        figure = tool_paths_3d(
            plan, view.calibration, view.poses.get(demo), f"{demo}: tool path (reference frame)"
        )
        pictures.append((png(figure), f"figure: tool path 3D ({demo})"))
    return pictures


def plan_rows(plan: Plan) -> list[dict[str, Any]]:
    """One row per operation: kind, robot, start and end time, waypoints, description."""
    return [
        {
            "operation": op.kind,
            "robot": op.robot,
            "start_s": round(float(op.times_s[0]), 2),
            "end_s": round(float(op.times_s[-1]), 2),
            "waypoints": len(op.times_s),
            "description": op.description,
        }
        for op in plan.operations
    ]
