"""Planner `hand-mimic`: the robot's gripper does what the demonstrator's hand did.

For each carry of the object (an unconstrained segment) the gripper follows the hand's
gripper-equivalent (`workbench.robotics.hand`: tool point, approach and closing axes) from the end
of the hand's last rest before the grasp, closes at the grasp, carries along the hand's path,
opens at the release and follows the hand's retreat until it rests; its opening is the hand's,
kept within the gripper's range and wide enough to clear the object while reaching and
leaving. The demonstrated timing is kept, slowed where it would exceed the carry and turn
speeds. Transits between carries, pushes (constrained segments) and the final return to the
start posture are planned as `pick-push` plans them; the plan and program file are the same.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.errors import PlanningError
from workbench.framework.stages import Progress
from workbench.model import Calibration, MarkerPath, Plan, PosePath, Segmentation
from workbench.robotics.arm import Arm, WaypointFailure
from workbench.robotics.hand import gripper_path
from workbench.robotics.hand_events import Carry, carries
from workbench.robotics.hand_tool import fingers_swapped, tool_poses
from workbench.robotics.planbuilder import (
    Leg,
    PlanBuilder,
    Samples,
    durations,
    plan_segments,
    planning_arms,
    table_plane,
)
from workbench.robotics.poses import filled_transforms, mean_transform
from workbench.robotics.settings import Settings
from workbench.scene import Scene


class HandMimicPlanner:
    """The `hand-mimic` planner (parameters as `pick-push`'s)."""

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
        markers: MarkerPath | None = None,
    ) -> Plan:
        """Plan one demonstration from its hand markers (`markers`, the reconstructed ones)."""
        if markers is None or not scene.hand_markers:
            raise PlanningError(
                "hand-mimic follows the demonstrator's hand: the scene needs [hand] markers "
                "wrist, thumb and index, and the planner the demonstration's markers"
            )
        gripper = gripper_path(markers, scene.hand.geometry)
        if np.count_nonzero(gripper.valid) < 2:
            raise PlanningError(f"{demo}: the hand's three markers are never all reconstructed")
        objects = filled_transforms(poses)
        carried = carries(gripper, segmentation, scene.fps)
        tools = held_by_the_object(tool_poses(gripper, scene.fps), objects, carried)
        hand = HandMotion(
            {
                "as the hand holds it": filled_transforms(tools),
                "fingers swapped": filled_transforms(fingers_swapped(tools)),
            },
            np.interp(
                np.arange(len(gripper.valid)),
                np.flatnonzero(gripper.valid),
                gripper.opening_m[gripper.valid],
            ),
            {carry.segment: carry for carry in carried},
            1.0 / scene.fps,
        )
        plane = table_plane(segmentation, objects)
        with planning_arms(scene, calibration, plane, self.settings.limits) as arms:
            builder = MimicBuilder(
                arms, self.settings, np.array(scene.object.size_m), plane, demo, hand, objects
            )
            return plan_segments(builder, objects, segmentation, calibration, progress)


def held_by_the_object(tools: PosePath, objects: np.ndarray, carried: list[Carry]) -> PosePath:
    """The tool path with every carry's frames, grasp to release, put where the object holds
    the tool: the object's pose [F, 4, 4] times the grasp (the mean tool pose in the object
    frame over the carry's frames with a tool pose). The object's markers fix that better
    than the hand's, and a hand marker hidden while carrying leaves no gap."""
    positions, quaternions = tools.positions_m.copy(), tools.quaternions_xyzw.copy()
    valid = tools.valid.copy()
    transforms = filled_transforms(tools)
    for carry in carried:
        held = np.arange(carry.grasp, carry.release + 1)
        seen = held[tools.valid[held]]
        if len(seen) == 0:
            continue
        grasp = mean_transform(np.linalg.inv(objects[seen]) @ transforms[seen])
        placed = objects[held] @ grasp
        positions[held] = placed[:, :3, 3]
        quaternions[held] = Rotation.from_matrix(placed[:, :3, :3]).as_quat()
        valid[held] = True
    return dataclasses.replace(
        tools, positions_m=positions, quaternions_xyzw=quaternions, valid=valid
    )


@dataclass
class HandMotion:
    """The hand's gripper-equivalent at every frame, gaps filled: tool poses [F, 4, 4]
    (reference frame) as the hand holds the object and with the fingers swapped (the same
    grasp to a parallel gripper), openings [F] (m); its carries by segment; the frame period."""

    tools: dict[str, np.ndarray]
    openings_m: np.ndarray
    carries: dict[int, Carry]
    period_s: float


class MimicBuilder(PlanBuilder):
    """`pick-push`'s plan builder, its pick-and-place replaced by following the hand."""

    def __init__(
        self,
        arms: list[Arm],
        settings: Settings,
        size_m: np.ndarray,
        plane: np.ndarray,
        demo: str,
        hand: HandMotion,
        objects: np.ndarray,
    ) -> None:
        super().__init__(arms, settings, size_m, plane, demo)
        self.hand = hand
        self.objects = objects

    def _pick_place(self, index: int, path: np.ndarray) -> None:
        carry = self.hand.carries[index]
        if np.isnan(carry.holding_opening_m):
            raise PlanningError(
                f"segment {index} (unconstrained): the hand's thumb and index markers are "
                "never both reconstructed while it carries, so its grip is unknown"
            )
        failures = []
        for arm in self._arm_order():
            for name, tools in self.hand.tools.items():
                try:
                    leg = self._mimic_leg(arm, carry, path, tools)
                except WaypointFailure as error:
                    failures.append(f"robot '{arm.name}', {name}: {error}")
                    continue
                description = (
                    f"pick and place as the hand did, {name} (frames {carry.grasp}-{carry.release})"
                )
                self._emit_leg(leg, "pick_place", index, description)
                return
        raise PlanningError(
            f"segment {index} (unconstrained): no robot follows the hand: " + "; ".join(failures)
        )

    def _mimic_leg(self, arm: Arm, carry: Carry, path: np.ndarray, tools: np.ndarray) -> Leg:
        """Transit to where the hand's approach starts, then approach, grasp, carry, release
        and retreat along the hand's own path."""
        s = self.settings
        hold_m = carry.holding_opening_m
        clear_m = min(hold_m + 2 * s.grasp_clearance_m, arm.gripper.max_opening_m)
        openings = np.clip(self.hand.openings_m, clear_m, arm.gripper.max_opening_m)
        approach = np.arange(carry.approach_start, carry.grasp + 1)
        held = np.arange(carry.grasp, carry.release + 1)
        retreat = np.arange(carry.release, carry.retreat_end + 1)
        samples = self._transit_to(arm, tools[approach[0]], openings[approach[0]], path[0])
        self._follow(samples, "approach", tools[approach], openings[approach])
        samples.phase = "grasp"
        samples.hold(0.0, hold_m, s.gripper_s)
        self._follow(samples, "carry", tools[held], 0.0, hold_m, self.objects[held])
        samples.phase = "release"
        samples.hold(openings[retreat[0]], openings[retreat[0]], s.gripper_s)
        self._follow(samples, "retreat", tools[retreat], openings[retreat])
        return self._solve(arm, samples)

    def _follow(
        self,
        samples: Samples,
        phase: str,
        tools: np.ndarray,
        command_m: float | np.ndarray,
        opening_m: float | np.ndarray | None = None,
        objects: np.ndarray | None = None,
    ) -> None:
        """Add the hand's tool poses [K, 4, 4] after the first, at the demonstrated pace or
        slower where it would exceed the carry and turn speeds; the fingers take
        `opening_m` (default: the commanded opening)."""
        s = self.settings
        timing = np.maximum(
            durations(tools, s.carry_speed_m_s, s.turn_speed_deg_s), self.hand.period_s
        )
        samples.phase = phase
        commands = np.broadcast_to(command_m, len(tools))
        openings = commands if opening_m is None else np.broadcast_to(opening_m, len(tools))
        samples.add(
            tools[1:],
            commands[1:],
            openings[1:],
            timing[1:],
            None if objects is None else objects[1:],
        )
