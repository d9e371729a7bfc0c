"""Bundle selector `hand-energy`: the hand trajectory bundle of the second paper.

Each demonstration is one member: its wrist, thumb and index paths and the gripper-equivalent
they give (`workbench.robotics.hand`). Each hand marker forms a bundle of its own across the
demonstrations, but a member is chosen whole, so that the chosen wrist, thumb and index keep
their spatial relationship. The cost of a member is the sum of its markers' energy costs
sum_k |x_k - x_(k-1)|^2; the robot must follow its gripper-equivalent poses (validated IK,
joint limits, manipulability; the `energy` selector's checks). The cheapest feasible member
is chosen, members with lost frames after complete ones.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from workbench.api import MarkerPath, PosePath, Scene, StageInputError
from workbench.robotics.hand import (
    HAND_MARKERS,
    GripperPath,
    gripper_path,
    hand_marker_positions,
    missing_hand_markers,
)
from workbench.robotics.hand_tool import fingers_swapped, tool_poses
from workbench.trajectory.align import energy_cost_m2, lost_frames
from workbench.trajectory.selection import (
    EnergySelector,
    Markers,
    MemberPaths,
    Poses,
    reason_of,
)

if TYPE_CHECKING:
    from workbench.robotics.feasibility import FeasibilityChecker


def hand_components(markers: MarkerPath, gripper: GripperPath) -> dict[str, np.ndarray]:
    """The hand markers' positions [F, 3] (NaN where unknown) and the tool point's (of the
    recording's gripper-equivalent `gripper`), by name."""
    positions, known = hand_marker_positions(markers)
    paths = {
        name: np.where(seen[:, None], path, np.nan)
        for name, path, seen in zip(HAND_MARKERS, positions, known, strict=True)
    }
    return {**paths, "tool": np.where(gripper.valid[:, None], gripper.tool_m, np.nan)}


class HandEnergySelector(EnergySelector):
    """The `hand-energy` bundle selector (parameters as `energy`'s)."""

    def paths(self, scene: Scene, poses: Poses, markers: Markers | None) -> MemberPaths:
        """The hand's paths: each member's cost is its hand markers' summed energy, its
        verdict the robots' following its gripper-equivalent poses."""
        missing = missing_hand_markers(marker.name for marker in scene.hand_markers)
        if not markers or missing:
            raise StageInputError(
                "hand-energy bundles the demonstrator's hand: the scene needs [hand] markers "
                f"{list(HAND_MARKERS)} (it lacks {missing}) and the demonstrations' "
                "reconstructed markers; check [hand] in scene.toml"
            )
        geometry = scene.hand.geometry
        names = list(markers)
        grippers = {name: gripper_path(markers[name], geometry) for name in names}
        components = {name: hand_components(markers[name], grippers[name]) for name in names}
        aligned = {
            part: self.aligned([components[name][part] for name in names])
            for part in ("tool", *HAND_MARKERS)
        }
        lost = {
            name: max(lost_frames(components[name][part]) for part in HAND_MARKERS)
            for name in names
        }

        def verdict(checker: FeasibilityChecker, name: str) -> tuple[bool, str]:
            return _verdict(checker, tool_poses(grippers[name], scene.fps))

        costs = {name: partial(_hand_cost, components[name]) for name in names}
        samples, tools = aligned["tool"]
        parts = {part: aligned[part][1] for part in HAND_MARKERS}
        return MemberPaths(
            samples, tools, lost, costs, verdict, parts, "checking hand bundle members"
        )


def _hand_cost(components: Mapping[str, np.ndarray]) -> float:
    """A member's cost: its hand markers' summed energy sum_k |x_k - x_(k-1)|^2 (m^2)."""
    return sum(energy_cost_m2(components[part]) for part in HAND_MARKERS)


def _verdict(checker: FeasibilityChecker, tools: PosePath) -> tuple[bool, str]:
    """Whether a robot follows the tool path as the hand holds the object, else with the
    fingers swapped (the same grasp); the reason of the first that works, or of both."""
    tries = {"as the hand holds it": tools, "fingers swapped": fingers_swapped(tools)}
    reasons = []
    for name, path in tries.items():
        checks = checker.check(path, tool_path=True)
        if checks[-1].feasible:
            return True, f"{reason_of(checks)}, {name}"
        reasons.append(f"{name}: {reason_of(checks)}")
    return False, "; ".join(reasons)
