"""The short table `workbench run` prints: one line per stage with its headline figures (each
stage's headline is declared in the stage table)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from workbench.framework.table import STAGE_TABLE


def stage_headlines(summary: Mapping[str, Any]) -> dict[str, str]:
    """Each stage's one-line headline of its figures in `summary`, in the stages' order."""
    return {
        entry.name: entry.headline(summary[entry.name])
        for entry in STAGE_TABLE
        if entry.name in summary
    }


def summary_table(summary: Mapping[str, Any], record: Mapping[str, Any]) -> str:
    """The table: stage, implementation, seconds, headline; `record` is run.json."""
    lines = [f"  {'stage':<16}{'implementation':<22}{'time':>8}  result"]
    for stage, headline in stage_headlines(summary).items():
        used = record["stages"][stage]
        lines.append(f"  {stage:<16}{used['name']:<22}{used['seconds']:>7.1f}s  {headline}")
    return "\n".join(lines)
