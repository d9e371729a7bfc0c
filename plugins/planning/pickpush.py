"""The `pick-push` planner: the core plan builder with its default carrier, the box grasps."""

from __future__ import annotations

from workbench.api import Calibration, Plan, PosePath, Progress, Scene, Segmentation
from workbench.robotics.planbuilder import SettingsPlanner, plan_demonstration


class PickPushPlanner(SettingsPlanner):
    """The `pick-push` planner."""

    def plan(
        self,
        scene: Scene,
        calibration: Calibration,
        demo: str,
        poses: PosePath,
        segmentation: Segmentation,
        progress: Progress,
    ) -> Plan:
        """Plan every moving segment of one demonstration in order."""
        objects = poses.filled().matrices()
        return plan_demonstration(
            scene, calibration, demo, objects, segmentation, self.settings, progress
        )
