"""The `pick-push` planner: the core plan builder with its default carrier, the box grasps."""

from __future__ import annotations

from workbench.robotics.planbuilder import SettingsPlanner


class PickPushPlanner(SettingsPlanner):
    """The `pick-push` planner: every unconstrained segment carried by the box grasps."""
