"""The report's metrics table: a run's figures graded against the project's tolerances, and
against the scene's `truth/` where it has the files (any of them may be missing)."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from workbench.errors import DataFileError
from workbench.framework.table import DEMO, ENTRIES, STAGE_TABLE
from workbench.grading.truth import (
    DemoTruth,
    load_demo_truth,
    reconstruction_errors,
    tracking_errors,
)
from workbench.model import GoalError, ReplayResult

if TYPE_CHECKING:
    from workbench.report.runs import RunView

Row = dict[str, Any]

# Pass/fail tolerances of the report's metrics table (the project's accuracy targets).
TOLERANCES = {
    "reprojection_rms_px": 0.5,
    "leave_one_out_rms_mm": 2.0,
    "tracking_median_px": 0.5,
    "tracking_p95_px": 1.5,
    "position_rms_mm": 2.0,
    "orientation_rms_deg": 1.0,
    "replay_position_mm": 5.0,
    "replay_orientation_deg": 3.0,
    "path_deviation_unconstrained_mm": 10.0,
    "path_deviation_constrained_mm": 15.0,
    "slip_mm": 2.0,
}


def check(metric: str, value: float, tolerance_key: str, source: str) -> Row:
    """A metric graded against TOLERANCES[tolerance_key]: pass when at most the tolerance."""
    tolerance = TOLERANCES[tolerance_key]
    return {
        "metric": metric,
        "value": round(value, 4),
        "tolerance": f"<= {tolerance}",
        "result": "pass" if value <= tolerance else "FAIL",
        "source": source,
    }


def note(metric: str, text: str) -> Row:
    """A row that states something, ungraded."""
    return {"metric": metric, "value": text, "tolerance": "", "result": "", "source": ""}


def goal_error(replay: ReplayResult, name: str) -> GoalError | None:
    """The replay's final error against the goal `name` ("truth", "reconstructed")."""
    return next((error for error in replay.goal_errors if error.goal == name), None)


def demonstrated_goal(replay: ReplayResult) -> GoalError | None:
    """The replay's final error against the demonstrated goal: the true one when known, else
    the reconstructed one."""
    return goal_error(replay, "truth") or goal_error(replay, "reconstructed")


def replay_passes(replay: ReplayResult) -> bool:
    """Whether the final error against the demonstrated goal is within the tolerances."""
    goal = demonstrated_goal(replay)
    return (
        goal is not None
        and 1000 * goal.position_error_m <= TOLERANCES["replay_position_mm"]
        and goal.orientation_error_deg <= TOLERANCES["replay_orientation_deg"]
    )


def events_text(replay: ReplayResult) -> str:
    """The replay's events in one line."""
    return "; ".join(
        f"{event.time_s:.2f} s {event.kind} ({event.robot or 'cell'}): {event.detail}"
        for event in replay.events
    )


def shortfalls_text(replay: ReplayResult) -> str:
    """The segments whose end pose the replay did not reach, in one line."""
    return "; ".join(shortfall.text() for shortfall in replay.shortfalls)


def replay_metric_rows(demo: str, replay: ReplayResult) -> list[Row]:
    """A replay graded against the tolerances: the final pose against the demonstrated goal
    (truth when present), the mean path deviation per segment, the slip; events and the
    segments short of their demonstrated end pose noted."""
    goal = demonstrated_goal(replay)
    source = f"{demo}/replay.json"
    rows = []
    if goal is not None:
        name = f"replay {demo} final {{}} error vs {goal.goal} goal"
        rows += [
            check(
                name.format("position") + " (mm)",
                1000 * goal.position_error_m,
                "replay_position_mm",
                source,
            ),
            check(
                name.format("orientation") + " (deg)",
                goal.orientation_error_deg,
                "replay_orientation_deg",
                source,
            ),
        ]
    rows += [
        check(
            f"replay {demo} segment {d.segment} ({d.kind}) mean path deviation (mm)",
            1000 * d.mean_m,
            f"path_deviation_{d.kind}_mm",
            source,
        )
        for d in replay.segment_deviations
    ]
    rows.append(
        check(f"replay {demo} largest slip (mm)", 1000 * replay.max_slip_m, "slip_mm", source)
    )
    rows.append(note(f"replay {demo} events", events_text(replay) or "none"))
    rows.append(
        note(f"replay {demo} segments short of their end pose", shortfalls_text(replay) or "none")
    )
    return rows


def calibration_metric_rows(view: RunView) -> list[Row]:
    """Each camera's reprojection RMS and the leave-one-out RMS, graded."""
    if view.calibration is None:
        return []
    quality = view.calibration.quality
    rows = [
        check(
            f"calibration {name} reprojection RMS (px)",
            rms_px,
            "reprojection_rms_px",
            "calibration.json",
        )
        for name, rms_px in quality.reprojection_rms_px.items()
    ]
    if math.isfinite(quality.leave_one_out_rms_mm):
        rows.append(
            check(
                "calibration leave-one-out RMS (mm)",
                quality.leave_one_out_rms_mm,
                "leave_one_out_rms_mm",
                "calibration.json",
            )
        )
    return rows


def recorded_figure_rows(record: dict[str, Any]) -> list[Row]:
    """Every numeric headline figure run.json records per stage and demonstration, ungraded."""
    return [
        {
            "metric": f"{stage} {demo} {key}",
            "value": value,
            "tolerance": "",
            "result": "",
            "source": "run.json",
        }
        for stage, entry in record.get("stages", {}).items()
        for demo, figures in entry.get("figures", {}).items()
        if isinstance(figures, dict)
        for key, value in figures.items()
        if isinstance(value, int | float) and not isinstance(value, bool)
    ]


def _tracking_rows(view: RunView, demo: str, truth: DemoTruth) -> list[Row]:
    if demo not in view.tracks or truth.pixels_px is None:
        return []
    errors = tracking_errors(view.tracks[demo], truth)
    source = f"truth/{demo}"
    return [
        check(
            f"tracking {demo} median error (px)", errors["median_px"], "tracking_median_px", source
        ),
        check(
            f"tracking {demo} 95th percentile error (px)",
            errors["p95_px"],
            "tracking_p95_px",
            source,
        ),
    ]


def _reconstruction_rows(view: RunView, demo: str, truth: DemoTruth) -> list[Row]:
    if demo not in view.markers or demo not in view.poses or truth.markers_m is None:
        return []
    errors = reconstruction_errors(view.markers[demo], view.poses[demo], truth)
    source = f"truth/{demo}"
    return [
        check(
            f"object {demo} position RMS (mm)", errors["position_rms_mm"], "position_rms_mm", source
        ),
        check(
            f"object {demo} orientation RMS (deg)",
            errors["orientation_rms_deg"],
            "orientation_rms_deg",
            source,
        ),
    ]


TRUTH_GRADERS: tuple[tuple[str, Callable[[RunView, str, DemoTruth], list[Row]]], ...] = (
    ("tracker", _tracking_rows),
    ("reconstructor", _reconstruction_rows),
)
"""Each grader against truth, with the stage whose figures it grades."""


def truth_rows(view: RunView) -> list[Row]:
    """Tracking and reconstruction graded against truth/<demo>/, each where its files are."""
    if view.scene is None or not (view.scene.root / "truth").is_dir():
        return []
    rows = []
    for demo in view.demos:
        if not (Path(view.scene.root) / "truth" / demo / "poses.csv").is_file():
            continue
        try:
            truth = load_demo_truth(view.scene.root, demo)
        except (OSError, KeyError, ValueError, DataFileError) as error:
            rows.append(note(f"truth/{demo}", f"cannot be read: {type(error).__name__} {error}"))
            continue
        for stage, grade in TRUTH_GRADERS:
            rows += withheld(grade(view, demo, truth), view, stage, demo)
    return rows


def files_behind(stage: str, demo: str | None) -> set[str]:
    """The run-folder files (relative paths) that `stage`'s figures for `demo` (None: figures
    of no demonstration) rest on: the stage's own outputs and every input, through the
    stages that wrote them."""
    files: set[str] = set()
    stages = [stage]
    while stages:
        entry = ENTRIES[stages.pop()]
        for name in (*entry.writes, *entry.reads):
            if name.startswith(DEMO) and demo is None:
                continue
            path = name.replace(DEMO, f"{demo}/", 1)
            if path not in files:
                files.add(path)
                stages += [other.name for other in STAGE_TABLE if name in other.writes]
    return files


def withheld(rows: list[Row], view: RunView, stage: str, demo: str | None) -> list[Row]:
    """`rows` (graded figures of `stage` for `demo`) with no pass or FAIL where a file they
    rest on is missing or cannot be read: the result names that file instead."""
    damaged = sorted(files_behind(stage, demo) & view.problems.keys())
    if not damaged:
        return rows
    result = f"not graded: {', '.join(damaged)} missing or unreadable"
    return [row | {"result": result} if row["result"] else row for row in rows]


def problem_rows(view: RunView) -> list[Row]:
    """A row per stage file that is missing or cannot be read."""
    return [
        {
            "metric": f"file {path}",
            "value": text,
            "tolerance": "",
            "result": "MISSING" if text.startswith("missing") else "UNREADABLE",
            "source": path,
        }
        for path, text in view.problems.items()
    ]


def metric_rows(view: RunView) -> list[Row]:
    """The run's headline figures, graded against the tolerances (truth/ where it exists);
    first, the stage files that are missing or cannot be read, and no figure resting on one
    of those is graded."""
    rows = problem_rows(view) + withheld(calibration_metric_rows(view), view, "calibrator", None)
    rows += recorded_figure_rows(view.record)
    for demo, replay in view.replays.items():
        rows += withheld(replay_metric_rows(demo, replay), view, "executor", demo)
    return rows + truth_rows(view)
