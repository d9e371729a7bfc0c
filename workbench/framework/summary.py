"""The short table `workbench run` prints: one line per stage with its headline figures (each
stage's headline is declared in the stage table)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from workbench.framework.table import STAGE_TABLE


def summary_table(summary: Mapping[str, Any], record: Mapping[str, Any]) -> str:
    """The table: stage, implementation, seconds, headline; `record` is run.json."""
    lines = [f"  {'stage':<16}{'implementation':<22}{'time':>8}  result"]
    for entry in STAGE_TABLE:
        if entry.name not in summary:
            continue
        used = record["stages"][entry.name]
        lines.append(
            f"  {entry.name:<16}{used['name']:<22}{used['seconds']:>7.1f}s  "
            f"{entry.headline(summary[entry.name])}"
        )
    return "\n".join(lines)
