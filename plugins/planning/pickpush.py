"""The `pick-push` planner: the core plan builder applied segment by segment."""

from __future__ import annotations

import numpy as np

from workbench.framework.stages import Progress
from workbench.model import Calibration, Plan, PosePath, Segmentation
from workbench.robotics.planbuilder import PlanBuilder, plan_segments, planning_arms, table_plane
from workbench.robotics.poses import filled_transforms
from workbench.robotics.settings import Settings
from workbench.scene import Scene


class PickPushPlanner:
    """The `pick-push` planner."""

    def __init__(self, **parameters: float) -> None:
        self.settings = Settings.from_parameters(parameters)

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
        objects = filled_transforms(poses)
        plane = table_plane(segmentation, objects)
        with planning_arms(scene, calibration, plane, self.settings.limits) as arms:
            builder = PlanBuilder(arms, self.settings, np.array(scene.object.size_m), plane, demo)
            return plan_segments(builder, objects, segmentation, calibration, progress)
