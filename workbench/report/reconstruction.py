"""Reconstruction figures: how much of each demonstration has an object pose."""

from __future__ import annotations

from typing import Any

from workbench.report.runs import RunView


def reconstruction_rows(view: RunView) -> list[dict[str, Any]]:
    """Per demonstration: the fraction of frames with a valid object pose, and the markers."""
    return [
        {
            "demo": demo,
            "valid_pose_fraction": round(float(poses.valid.mean()), 4),
            "markers": ", ".join(view.markers[demo].marker_names) if demo in view.markers else "",
        }
        for demo, poses in view.poses.items()
    ]
