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
from functools import partial

import numpy as np

from workbench.api import (
    Carry,
    MarkerPath,
    PlanningError,
    PosePath,
    Scene,
    Segmentation,
)
from workbench.geometry import pose_from_matrix
from workbench.robotics.arm import Arm
from workbench.robotics.hand import gripper_path, missing_hand_markers
from workbench.robotics.hand_events import carries
from workbench.robotics.hand_tool import fingers_swapped, tool_poses
from workbench.robotics.legs import Attempt, Leg, Samples, durations
from workbench.robotics.planbuilder import PlanBuilder, SettingsPlanner
from workbench.robotics.poses import mean_transform


def hand_carrier(
    scene: Scene,
    demo: str,
    objects: np.ndarray,
    segmentation: Segmentation,
    markers: MarkerPath | None,
) -> HandCarrier:
    """The carrier that follows the hand markers (`markers`, the reconstructed ones); the
    plan's `carries` are the hand's carries the gripper followed."""
    missing = missing_hand_markers(marker.name for marker in scene.hand_markers)
    if markers is None or missing:
        raise PlanningError(
            "hand-mimic follows the demonstrator's hand: the scene needs [hand] markers "
            f"wrist, thumb and index (it lacks {missing}), and the planner the demonstration's "
            "markers; check [hand] in scene.toml"
        )
    gripper = gripper_path(markers, scene.hand.geometry)
    if np.count_nonzero(gripper.valid) < 2:
        raise PlanningError(f"{demo}: the hand's three markers are never all reconstructed")
    carried = carries(gripper, segmentation, scene.fps)
    tools = held_by_the_object(tool_poses(gripper, scene.fps), objects, carried)
    hand = HandMotion(
        {
            "as the hand holds it": tools.filled().matrices(),
            "fingers swapped": fingers_swapped(tools).filled().matrices(),
        },
        np.interp(
            np.arange(len(gripper.valid)),
            np.flatnonzero(gripper.valid),
            gripper.opening_m[gripper.valid],
        ),
        {carry.segment: carry for carry in carried},
        1.0 / scene.fps,
    )
    return HandCarrier(hand, objects)


def held_by_the_object(tools: PosePath, objects: np.ndarray, carried: list[Carry]) -> PosePath:
    """The tool path with every carry's frames, grasp to release, put where the object holds
    the tool: the object's pose [F, 4, 4] times the grasp (the mean tool pose in the object
    frame over the carry's frames with a tool pose). The object's markers fix that better
    than the hand's, and a hand marker hidden while carrying leaves no gap."""
    positions, quaternions = tools.positions_m.copy(), tools.quaternions_xyzw.copy()
    valid = tools.valid.copy()
    transforms = tools.filled().matrices()
    for carry in carried:
        held = np.arange(carry.grasp, carry.release + 1)
        seen = held[tools.valid[held]]
        if len(seen) == 0:
            continue
        grasp = mean_transform(np.linalg.inv(objects[seen]) @ transforms[seen])
        positions[held], quaternions[held] = pose_from_matrix(objects[held] @ grasp)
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


class HandCarrier:
    """The plan builder's carrier for `hand-mimic`: each carry follows the hand."""

    def __init__(self, hand: HandMotion, objects: np.ndarray) -> None:
        self.hand = hand
        self.objects = objects

    def pick_place(self, builder: PlanBuilder, index: int, path: np.ndarray) -> None:
        """Follow the hand's carry of segment `index` with the first arm and tool path (as the
        hand holds it, fingers swapped) that can; the carry is recorded in the plan."""
        carry = self.hand.carries[index]
        if np.isnan(carry.holding_opening_m):
            raise PlanningError(
                f"segment {index} (unconstrained): the hand's thumb and index markers are "
                "never both reconstructed while it carries, so its grip is unknown"
            )
        frames = f"frames {carry.grasp}-{carry.release}"
        attempts = (
            Attempt(
                f"robot '{arm.name}', {name}",
                f"pick and place as the hand did, {name} ({frames})",
                partial(self._mimic_leg, builder, arm, carry, path, tools),
            )
            for arm in builder.arm_order()
            for name, tools in self.hand.tools.items()
        )
        failures: list[str] = []
        if not builder.emit_first(attempts, "pick_place", index, failures):
            raise PlanningError(
                f"segment {index} (unconstrained): no robot follows the hand: "
                + "; ".join(failures)
            )
        builder.carries.append(carry)

    def _mimic_leg(
        self, builder: PlanBuilder, arm: Arm, carry: Carry, path: np.ndarray, tools: np.ndarray
    ) -> Leg:
        """Transit to where the hand's approach starts, then approach, grasp, carry, release
        and retreat along the hand's own path."""
        s = builder.settings
        hold_m = carry.holding_opening_m
        clear_m = min(hold_m + 2 * s.grasp_clearance_m, arm.gripper.max_opening_m)
        openings = np.clip(self.hand.openings_m, clear_m, arm.gripper.max_opening_m)
        approach = np.arange(carry.approach_start, carry.grasp + 1)
        held = np.arange(carry.grasp, carry.release + 1)
        retreat = np.arange(carry.release, carry.retreat_end + 1)
        samples = builder.transit_to(arm, tools[approach[0]], openings[approach[0]], path[0])
        self._follow(builder, samples, "approach", tools[approach], openings[approach])
        samples.phase = "grasp"
        samples.hold(0.0, hold_m, s.gripper_s)
        self._follow(builder, samples, "carry", tools[held], 0.0, hold_m, self.objects[held])
        samples.phase = "release"
        samples.hold(openings[retreat[0]], openings[retreat[0]], s.gripper_s)
        self._follow(builder, samples, "retreat", tools[retreat], openings[retreat])
        return builder.solve(arm, samples)

    def _follow(
        self,
        builder: PlanBuilder,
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
        s = builder.settings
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


class HandMimicPlanner(SettingsPlanner):
    """The `hand-mimic` planner (parameters as `pick-push`'s): carries follow the hand."""

    carrier_of = staticmethod(hand_carrier)
