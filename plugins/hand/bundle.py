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
from typing import TYPE_CHECKING

import numpy as np

from workbench.framework.stages import Progress
from workbench.model import BundleMember, Calibration, MarkerPath, PosePath, TrajectoryBundle
from workbench.robotics.hand import (
    HAND_MARKERS,
    GripperPath,
    gripper_path,
    hand_marker_positions,
)
from workbench.robotics.hand_tool import fingers_swapped, tool_poses
from workbench.scene import Scene
from workbench.trajectory.align import (
    align_paths,
    energy_cost_m2,
    lost_frames,
    mean_and_envelope,
)
from workbench.trajectory.selection import EnergySelector, bridged_note, chosen, reason_of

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

    def select(
        self,
        scene: Scene,
        calibration: Calibration,
        poses: Mapping[str, PosePath],
        progress: Progress,
        markers: Mapping[str, MarkerPath] | None = None,
    ) -> TrajectoryBundle:
        """Bundle the demonstrations' hand trajectories and choose the cheapest feasible one."""
        if not markers or not scene.hand_markers:
            raise ValueError(
                "hand-energy bundles the demonstrator's hand: the scene needs [hand] markers "
                f"{list(HAND_MARKERS)} and the demonstrations' reconstructed markers"
            )
        geometry = scene.hand.geometry
        names = list(markers)
        grippers = {name: gripper_path(markers[name], geometry) for name in names}
        components = {name: hand_components(markers[name], grippers[name]) for name in names}
        aligned = {
            part: align_paths(
                [components[name][part] for name in names],
                self.sample_count,
                self.alignment_step_m,
            )
            for part in ("tool", *HAND_MARKERS)
        }
        samples, tools = aligned["tool"]
        mean, envelope = mean_and_envelope(tools)
        lost = {
            name: max(lost_frames(components[name][part]) for part in HAND_MARKERS)
            for name in names
        }
        members = self._members(scene, calibration, grippers, components, lost, progress)
        return TrajectoryBundle(
            members,
            samples,
            tools,
            mean,
            envelope,
            chosen(members, lost),
            list(HAND_MARKERS),
            np.stack([aligned[part][1] for part in HAND_MARKERS]),
        )

    def _members(
        self,
        scene: Scene,
        calibration: Calibration,
        grippers: Mapping[str, GripperPath],
        components: Mapping[str, Mapping[str, np.ndarray]],
        lost: Mapping[str, int],
        progress: Progress,
    ) -> list[BundleMember]:
        """Each demonstration's cost (its hand markers' summed energy) and feasibility (the
        robots following its gripper-equivalent poses)."""
        from workbench.robotics.feasibility import FeasibilityChecker  # loads PyBullet

        members = []
        with FeasibilityChecker(self._robots(scene, calibration), self.limits) as checker:
            for done, name in enumerate(grippers):
                progress("checking hand bundle members", done, len(grippers))
                tools = tool_poses(grippers[name], scene.fps)
                feasible, reason = _verdict(checker, tools)
                cost = sum(energy_cost_m2(components[name][part]) for part in HAND_MARKERS)
                members.append(
                    BundleMember(name, cost, feasible, reason + bridged_note(lost[name]))
                )
        progress("checking hand bundle members", len(grippers), len(grippers))
        return members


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
