"""The short table `workbench run` prints: one line per stage with its headline figures."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from workbench.framework.stages import STAGES


def _per_demo(figures: Mapping[str, Any], line: Callable[[Any], str]) -> str:
    return "; ".join(f"{demo}: {line(value)}" for demo, value in figures.items())


def _calibration(figures: Mapping[str, Any]) -> str:
    rms = [value for key, value in figures.items() if key.endswith("reprojection_rms_px")]
    return (
        f"reprojection {min(rms):.2f}-{max(rms):.2f} px, "
        f"leave-one-out {figures['leave_one_out_rms_mm']:.2f} mm"
    )


def _replay(figures: Mapping[str, Any]) -> str:
    goal = figures.get("truth_goal") or figures["reconstructed_goal"]
    which = "true" if "truth_goal" in figures else "reconstructed"
    worst_path = max(figures["path_deviation_mm"].values(), default=0.0)
    events = f", events: {', '.join(figures['events'])}" if figures["events"] else ""
    return (
        f"{goal['position_mm']:.1f} mm, {goal['orientation_deg']:.1f} deg from the {which} goal; "
        f"path within {worst_path:.1f} mm (mean per segment){events}"
    )


HEADLINES: dict[str, Callable[[Any], str]] = {
    "tracker": lambda f: _per_demo(
        f, lambda d: f"{d['frames']} frames, markers seen {100 * d['visible_fraction']:.0f}%"
    ),
    "calibrator": _calibration,
    "reconstructor": lambda f: _per_demo(
        f, lambda d: f"{100 * d['valid_pose_fraction']:.0f}% of frames posed"
    ),
    "segmenter": lambda f: _per_demo(f, lambda kinds: ", ".join(kinds)),
    "bundle_selector": lambda f: f"selected {f['selected']} of {len(f['members'])}",
    "planner": lambda f: _per_demo(
        f, lambda d: f"{', '.join(d['operations'])} ({d['duration_s']:.0f} s)"
    ),
    "executor": lambda f: _per_demo(f, _replay),
}


def summary_table(summary: Mapping[str, Any], record: Mapping[str, Any]) -> str:
    """The table: stage, implementation, seconds, headline; `record` is run.json."""
    lines = [f"  {'stage':<16}{'implementation':<22}{'time':>8}  result"]
    for stage in STAGES:
        if stage not in summary:
            continue
        used = record["stages"][stage]
        lines.append(
            f"  {stage:<16}{used['name']:<22}{used['seconds']:>7.1f}s  "
            f"{HEADLINES[stage](summary[stage])}"
        )
    return "\n".join(lines)
