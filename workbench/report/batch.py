"""A batch's summary: RUNS/batch.json, RUNS/batch.csv and RUNS/index.html, one row per scene.

A row holds the scene's status, the attempts its run took, each stage's seconds and the
headline figures its run.json records (those of summary.json): the worst reprojection RMS,
the smallest fraction of frames posed, the count of planned operations and the replay's final
error (the worst demonstration's, from the true goal where the scene has truth/, else from the
reconstructed one). The page is plain HTML, viewable offline; its links open each scene's
report, which (marimo's frontend) needs the folder served: `python -m http.server --directory
RUNS`. The batch notebook (notebooks/batch.py) reads batch.json.
"""

from __future__ import annotations

import datetime
from collections.abc import Mapping, Sequence
from html import escape
from pathlib import Path
from typing import Any

import workbench
from workbench.errors import WorkbenchError
from workbench.framework.batch import DONE, FAILED, SKIPPED, SceneOutcome
from workbench.framework.runfolder import RunFolder
from workbench.framework.summary import stage_headlines
from workbench.framework.table import STAGES
from workbench.io import read_json, write_csv, write_json, write_text

FIGURES = (
    "reprojection_rms_px",
    "valid_pose_fraction",
    "operations",
    "replay_goal",
    "replay_position_mm",
    "replay_orientation_deg",
    "max_slip_mm",
    "shortfalls",
)
COLUMNS = (
    "scene", "status", "attempts", "seconds", *(f"{stage}_s" for stage in STAGES), *FIGURES,
    "run", "report", "error",
)  # fmt: skip
STATUSES = (DONE, SKIPPED, FAILED)
PAGE_COLUMNS = (
    "status", "attempts", "seconds", "replay_position_mm", "replay_orientation_deg",
    "replay_goal", "operations", "error",
)  # fmt: skip


def _readable(path: Path) -> dict[str, Any]:
    try:
        return read_json(path) if path.is_file() else {}
    except WorkbenchError:
        return {}


def _worst(values: Sequence[float | None], pick: Any = max) -> float | None:
    present = [value for value in values if value is not None]
    return pick(present) if present else None


def headline_figures(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The row's figures from a run's summary.json (None where the run has none)."""
    replays = summary.get("executor", {})
    goal = "truth" if any("truth_goal" in figures for figures in replays.values()) else None
    goal = goal or ("reconstructed" if replays else None)
    errors = [figures.get(f"{goal}_goal", {}) for figures in replays.values()]
    rms = summary.get("calibrator", {}).get("reprojection_rms_px", {})
    posed = [f["valid_pose_fraction"] for f in summary.get("reconstructor", {}).values()]
    plans = summary.get("planner", {}).values()
    return {
        "reprojection_rms_px": _worst([round(value, 3) for value in rms.values()]),
        "valid_pose_fraction": _worst(posed, min),
        "operations": sum(len(plan["operations"]) for plan in plans) if plans else None,
        "replay_goal": goal,
        "replay_position_mm": _worst([error.get("position_mm") for error in errors]),
        "replay_orientation_deg": _worst([error.get("orientation_deg") for error in errors]),
        "max_slip_mm": _worst([figures.get("max_slip_mm") for figures in replays.values()]),
        "shortfalls": sum(len(f["shortfalls"]) for f in replays.values()) if replays else None,
    }


def _iso(seconds: float | None) -> str | None:
    if seconds is None:
        return None
    return datetime.datetime.fromtimestamp(seconds, datetime.UTC).isoformat(timespec="seconds")


def batch_row(outcome: SceneOutcome, out: Path) -> dict[str, Any]:
    """One scene's row of batch.json: the CSV's columns, then its headlines and details."""
    run = RunFolder(outcome.run)
    stages = _readable(run.record_path).get("stages", {}) if outcome.status != FAILED else {}
    summary = {stage: used["figures"] for stage, used in stages.items()}
    report = run.report_dir / "index.html"
    return {
        "scene": outcome.name,
        "status": outcome.status,
        "attempts": outcome.attempts,
        "seconds": None if outcome.seconds is None else round(outcome.seconds, 2),
        **{f"{stage}_s": stages.get(stage, {}).get("seconds") for stage in STAGES},
        **(headline_figures(summary) if summary else dict.fromkeys(FIGURES)),
        "run": str(outcome.run.relative_to(out)),
        "report": str(report.relative_to(out)) if summary and report.is_file() else None,
        "error": outcome.error,
        "scene_folder": str(outcome.scene),
        "headlines": stage_headlines(summary),
        "warnings": outcome.warnings,
        "worker": outcome.worker,
        "started": _iso(outcome.started),
        "finished": _iso(outcome.finished),
        "detail": outcome.detail,
    }


def write_batch_summary(out: Path, outcomes: Sequence[SceneOutcome]) -> list[Path]:
    """Write RUNS/batch.json, batch.csv and index.html; their paths."""
    rows = [batch_row(outcome, out) for outcome in outcomes]
    counts = {status: sum(row["status"] == status for row in rows) for status in STATUSES}
    batch = {"workbench": workbench.__version__, "counts": counts, "scenes": rows}
    paths = [out / "batch.json", out / "batch.csv", out / "index.html"]
    write_json(paths[0], batch)
    cells = [["" if row[column] is None else row[column] for column in COLUMNS] for row in rows]
    write_csv(paths[1], COLUMNS, cells)
    write_text(paths[2], batch_page(batch))
    return paths


def _cell(row: Mapping[str, Any], column: str) -> str:
    value = row[column]
    return "" if value is None else escape(str(value))


def _scene_cell(row: Mapping[str, Any]) -> str:
    name = escape(row["scene"])
    title = escape("\n".join(f"{stage}: {line}" for stage, line in row["headlines"].items()))
    if row["report"]:
        return f'<a href="{escape(row["report"])}" title="{title}">{name}</a>'
    return f'<span title="{title}">{name}</span>'


def batch_page(batch: Mapping[str, Any]) -> str:
    """The offline page of a batch: counts, then a row per scene linking to its report."""
    counts = ", ".join(f"{count} {status}" for status, count in batch["counts"].items())
    header = "".join(f"<th>{escape(column)}</th>" for column in ("scene", *PAGE_COLUMNS))
    body = "\n".join(
        f'<tr class="{escape(row["status"])}"><td>{_scene_cell(row)}</td>'
        + "".join(f"<td>{_cell(row, column)}</td>" for column in PAGE_COLUMNS)
        + "</tr>"
        for row in batch["scenes"]
    )
    return PAGE.format(counts=escape(counts), header=header, body=body)


PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Workbench batch</title>
<style>
body {{ font: 15px/1.45 sans-serif; margin: 2em; }}
table {{ border-collapse: collapse; }}
th, td {{ border-bottom: 1px solid #ddd; padding: 0.3em 0.7em; text-align: left; }}
tr.failed td {{ background: #fde8e8; }}
tr.skipped td {{ color: #666; }}
</style></head><body>
<h1>Workbench batch</h1>
<p>{counts}. Replay errors are the worst demonstration's final error (mm, deg) from the true
goal where the scene has truth/, else from the reconstructed one. A scene's name links to its
report, which loads marimo's frontend and needs this folder served:
<code>python -m http.server --directory .</code>, then open http://localhost:8000/.</p>
<table><thead><tr>{header}</tr></thead>
<tbody>
{body}
</tbody></table>
</body></html>
"""


def read_batch(out: Path) -> dict[str, Any]:
    """A batch's batch.json."""
    return read_json(out / "batch.json")


def table_rows(batch: Mapping[str, Any]) -> list[dict[str, Any]]:
    """batch.json's rows with the CSV's columns, for a table."""
    return [{column: row[column] for column in COLUMNS} for row in batch["scenes"]]


def replay_error_picture(batch: Mapping[str, Any]) -> tuple[bytes, str] | None:
    """Histograms of the scenes' replay final errors, position and orientation; None when no
    scene of the batch was replayed."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from workbench.report.drawing import png

    rows = [row for row in batch["scenes"] if row["replay_position_mm"] is not None]
    if not rows:
        return None
    figure, axes = plt.subplots(1, 2, figsize=(8.0, 2.6))
    for ax, column, label in (
        (axes[0], "replay_position_mm", "final position error (mm)"),
        (axes[1], "replay_orientation_deg", "final orientation error (deg)"),
    ):
        ax.hist([row[column] for row in rows], bins=max(5, len(rows) // 2), color="#1f77b4")
        ax.set_xlabel(label)
        ax.set_ylabel("scenes")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    figure.suptitle(f"Replay errors of {len(rows)} scenes (worst demonstration of each)")
    return png(figure), "figure: replay errors"
