"""Trajectory bundle figures: the members' aligned paths and the envelope; for a hand bundle,
the paths per hand marker and, per demonstration, the gripper opening with the carries the
hand-mimic planner found (plan.json's `carries`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from workbench.grading.truth import load_true_gripper
from workbench.model import BundleMember, TrajectoryBundle
from workbench.report.drawing import Picture, axes_3d, equal_aspect, kind_label, labelled_3d, png
from workbench.report.runs import RunView, hand_demos
from workbench.robotics.hand import GripperPath, gripper_path

PHASE_COLOURS = {"approach": "#bcbd22", "transport": "#ff7f0e", "retreat": "#17becf"}
NO_CARRIES = "no carries in its plan.json (no hand-mimic plan, or one saved without them)"


def _member_label(member: BundleMember, chosen: bool) -> str:
    selected = " (selected)" if chosen else ""
    return f"{member.demo}{selected}{'' if member.feasible else ' infeasible'}"


def _member_paths(axes: Any, bundle: TrajectoryBundle, paths: np.ndarray) -> None:
    """Each member's path (`paths` [member, sample, xyz]), the selected one thick."""
    for member, path in zip(bundle.members, paths, strict=True):
        chosen = member.demo == bundle.selected
        axes.plot(
            *path.T,
            linewidth=3 if chosen else 1,
            alpha=1.0 if chosen else 0.6,
            label=_member_label(member, chosen),
        )


def bundle_paths(bundle: TrajectoryBundle) -> Figure:
    """Every member's aligned path, the chosen one highlighted, the mean dashed."""
    figure, axes = axes_3d(f"trajectory bundle: selected {bundle.selected}")
    _member_paths(axes, bundle, bundle.member_positions_m)
    axes.plot(*bundle.mean_m.T, "k--", linewidth=1, label="mean")
    equal_aspect(axes, bundle.member_positions_m.reshape(-1, 3))
    axes.legend(fontsize=7)
    return figure


def bundle_envelope(bundle: TrajectoryBundle) -> Figure:
    """The bundle's envelope (largest member distance from the mean) along progress."""
    figure, axes = plt.subplots(figsize=(6, 2.0))
    axes.plot(bundle.progress, 1000 * bundle.envelope_m, color="black")
    axes.set_xlabel("progress")
    axes.set_ylabel("envelope (mm)")
    axes.set_title("bundle envelope", fontsize=9)
    return figure


def hand_bundle_paths(bundle: TrajectoryBundle) -> Figure:
    """A hand bundle: for the tool point and each hand marker, every member's aligned path,
    the selected one thick."""
    parts = {"tool point": bundle.member_positions_m}
    parts |= dict(zip(bundle.components, bundle.component_positions_m, strict=True))
    columns = 2
    rows = math.ceil(len(parts) / columns)
    figure = plt.figure(figsize=(4.2 * columns, 3.8 * rows))
    for index, (name, paths) in enumerate(parts.items()):
        axes = labelled_3d(figure.add_subplot(rows, columns, index + 1, projection="3d"), name)
        _member_paths(axes, bundle, paths)
        equal_aspect(axes, paths.reshape(-1, 3))
    figure.axes[0].legend(fontsize=7)
    figure.suptitle(f"hand trajectory bundle: selected {bundle.selected}", fontsize=10)
    figure.subplots_adjust(left=0.02, right=0.95, bottom=0.04, top=0.92, wspace=0.1, hspace=0.15)
    return figure


def _carry_spans(carry: Any) -> tuple[tuple[str, int, int], ...]:
    """A carry's phases as (name, first frame index, last frame index)."""
    return (
        ("approach", carry.approach_start, carry.grasp - 1),
        ("transport", carry.grasp, carry.release),
        ("retreat", carry.release + 1, carry.retreat_end),
    )


def opening_timeline(
    gripper: GripperPath,
    carries: Sequence[Any],
    title: str,
    truth_opening: np.ndarray | None = None,
) -> Figure:
    """The hand's gripper opening (mm) over the frames, each carry's approach, transport and
    retreat shaded, grasp and release marked; the true opening (`truth_opening` [frame], m)
    drawn thin when given. `carries` are plan.json's (frame indices into `gripper`)."""
    figure, axes = plt.subplots(figsize=(7.2, 2.4))
    frames = gripper.frames
    shown: set[str] = set()
    for carry in carries:
        for phase, first, last in _carry_spans(carry):
            if last >= first:
                axes.axvspan(
                    frames[first] - 0.5,
                    frames[last] + 0.5,
                    color=PHASE_COLOURS[phase],
                    alpha=0.2,
                    label=kind_label(phase, shown),
                )
    axes.plot(frames, 1000 * gripper.opening_m, color="black", linewidth=1.2, label="hand")
    if truth_opening is not None:
        axes.plot(1000 * truth_opening, color="#d62728", linewidth=0.6, label="truth")
    for carry in carries:
        for event, index, style in (("grasp", carry.grasp, "--"), ("release", carry.release, ":")):
            axes.axvline(
                frames[index],
                color="black",
                linewidth=1,
                linestyle=style,
                label=kind_label(event, shown),
            )
    axes.set_xlabel("frame")
    axes.set_ylabel("opening (mm)")
    axes.set_title(title, fontsize=9)
    axes.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    figure.subplots_adjust(right=0.8)  # the legend beside the axes, inside the figure
    return figure


def true_opening(view: RunView, demo: str) -> np.ndarray | None:
    """The true gripper opening [frame] (m) of truth/<demo>/gripper.csv; None without it."""
    truth = load_true_gripper(view.scene.root, demo)
    if truth is None:
        return None
    opening = np.full(truth.frames.max() + 1, np.nan)
    opening[truth.frames] = truth.opening_m
    return opening


def bundle_pictures(bundle: TrajectoryBundle) -> list[Picture]:
    """The members' aligned paths and the envelope."""
    return [
        (png(bundle_paths(bundle)), "figure: bundle paths"),
        (png(bundle_envelope(bundle)), "figure: bundle envelope"),
    ]


def hand_bundle_pictures(bundle: TrajectoryBundle) -> list[Picture]:
    """The hand bundle's paths per hand marker and for the tool point."""
    return [(png(hand_bundle_paths(bundle)), "figure: hand bundle paths")]


def opening_pictures(view: RunView) -> tuple[list[Picture], list[str]]:
    """Per demonstration with hand markers: the gripper opening its markers give, with the
    carries of its plan.json, over the true opening when the scene has it; and a note for
    each demonstration left out (its plan saved no carries)."""
    geometry = view.scene.hand.geometry
    pictures, notes = [], []
    for demo in hand_demos(view):
        plan = view.plans.get(demo)
        if plan is None or not plan.carries:
            notes.append(f"{demo}: no gripper opening figure, {NO_CARRIES}")
            continue
        gripper = gripper_path(view.markers[demo], geometry)
        title = f"{demo}: gripper opening"
        figure = opening_timeline(gripper, plan.carries, title, true_opening(view, demo))
        pictures.append((png(figure), f"figure: gripper opening ({demo})"))
    return pictures, notes


def bundle_rows(bundle: TrajectoryBundle) -> list[dict[str, Any]]:
    """One row per member: selected, cost, feasible and why not."""
    return [
        {
            "demo": member.demo,
            "selected": member.demo == bundle.selected,
            "cost_m2": round(member.cost_m2, 6),
            "feasible": member.feasible,
            "reason": member.reason,
        }
        for member in bundle.members
    ]
