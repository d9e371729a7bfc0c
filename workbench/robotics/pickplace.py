"""Pick-and-place with the box grasps: an unconstrained segment carried whole by one robot and
grasp, or in two legs through a put-down on the table (a regrasp by the same robot, a hand-over
to another) where no single one can. See docs/planning.md."""

from __future__ import annotations

from collections.abc import Iterator
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from workbench.errors import PlanningError
from workbench.robotics.arm import Arm, WaypointFailure
from workbench.robotics.gripper import Grasp, box_grasps
from workbench.robotics.legs import Attempt, Leg, RobotState, check_ends, durations, offset_along
from workbench.robotics.poses import interpolate, resting_on, thinned

if TYPE_CHECKING:
    from workbench.robotics.planbuilder import PlanBuilder

MAX_HANGING_ARM_M = 0.005
"""A grasp whose carry puts the object's weight further than this beside its closing axis is
tried after the others (see `hanging_arm_m`)."""

SHOWN_FAILURES = 12
"""Attempts a refused carry lists: the first and the last half of them."""

Reach = tuple[Arm, Grasp, int, int]
"""An arm and grasp, the last waypoint it reaches from the start and the first from which it
reaches the end."""


class GraspCarrier:
    """How `pick-push` carries: the object's box grasps, tried from above first, by the arm
    that moved last first; a put-down splits a carry no single arm and grasp can do."""

    def pick_place(self, builder: PlanBuilder, index: int, path: np.ndarray) -> None:
        """Carry the object along `path` (object poses [K, 4, 4]) for segment `index`."""
        s = builder.settings
        gripper = builder.arms[0].gripper
        grasps = box_grasps(builder.size_m, gripper, s.grasp_clearance_m, s.grasp_depth_m)
        if not grasps:
            span = gripper.max_opening_m - 2 * s.grasp_clearance_m
            raise PlanningError(
                f"segment {index} (unconstrained): gripper span: the object's closest faces "
                f"are {min(builder.size_m):.3f} m apart, the gripper holds at most {span:.3f} m "
                f"({gripper.max_opening_m:.3f} m open, {s.grasp_clearance_m:.3f} m clearance "
                "each side)"
            )
        failures: list[str] = []
        attempts = (
            Attempt(
                f"robot '{arm.name}', grasp '{grasp.name}'",
                f"pick and place, grasp {grasp.name}",
                partial(_checked_carry_leg, builder, arm, grasp, path),
            )
            for tier in _grasp_tiers(builder, grasps, path)
            for arm in builder.arm_order()
            for grasp in tier
        )
        if not builder.emit_first(attempts, "pick_place", index, failures):
            _split_carry(builder, grasps, index, path, failures)


def carry_leg(builder: PlanBuilder, arm: Arm, grasp: Grasp, path: np.ndarray) -> Leg:
    """Approach, grasp, carry the object along `path`, release, retreat."""
    s = builder.settings
    kept = thinned(path, s.step_m, s.step_deg)
    tools = path[kept] @ grasp.T_object_from_tool
    open_m = min(grasp.width_m + 2 * s.grasp_clearance_m, arm.gripper.max_opening_m)
    approach = offset_along(tools[0], 2, -s.approach_m)
    samples = builder.transit_to(arm, approach, open_m, path[0])
    builder.straight(samples, "approach", tools[0], open_m, open_m, s.carry_speed_m_s / 2)
    samples.phase = "grasp"
    samples.hold(0.0, grasp.width_m, s.gripper_s)
    samples.phase = "carry"
    timing = durations(tools, s.carry_speed_m_s, s.turn_speed_deg_s)
    samples.add(tools[1:], 0.0, grasp.width_m, timing[1:], path[kept][1:])
    samples.phase = "release"
    samples.hold(open_m, open_m, s.gripper_s)
    retreat = offset_along(tools[-1], 2, -s.approach_m)
    builder.straight(samples, "retreat", retreat, open_m, open_m, s.carry_speed_m_s / 2)
    return builder.solve(arm, samples)


def _checked_carry_leg(builder: PlanBuilder, arm: Arm, grasp: Grasp, path: np.ndarray) -> Leg:
    check_ends(arm, path @ grasp.T_object_from_tool, grasp.width_m)
    return carry_leg(builder, arm, grasp, path)


def _grasp_tiers(builder: PlanBuilder, grasps: list[Grasp], path: np.ndarray) -> list[list[Grasp]]:
    """The grasps in tiers, each tried by every arm before the next: grasps that gravity does
    not turn about their closing axis during the carry (see `hanging_arm_m`) first, square to
    a face before through an edge; within a tier from above first, by how closely the
    approach points down the table normal."""
    up = builder.plane[:3]

    def tier(grasp: Grasp) -> tuple[bool, bool]:
        return hanging_arm_m(path, grasp, up) > MAX_HANGING_ARM_M, grasp.through_edge

    def downward(grasp: Grasp) -> float:
        return float((path[0, :3, :3] @ grasp.T_object_from_tool[:3, 2]) @ up)

    tiers: dict[tuple[bool, bool], list[Grasp]] = {}
    for grasp in sorted(grasps, key=downward):
        tiers.setdefault(tier(grasp), []).append(grasp)
    return [tiers[key] for key in sorted(tiers)]


def hanging_arm_m(path: np.ndarray, grasp: Grasp, up: np.ndarray) -> float:
    """The largest lever arm (m) of the object's weight about the grasp's closing axis along
    `path` (object poses [K, 4, 4]): how far the centre lies beside the line through both
    contacts, across the pull of gravity.

    Flat pads hold a box against turning about any axis but the one through both contacts,
    where only their friction torque does: held from above, the box hangs from that axis with
    its centre below it, and a carry rolling it about that axis swings the centre out."""
    tool = grasp.T_object_from_tool
    closing, centre = tool[:3, 1], -tool[:3, 3]  # the object's centre, from the tool point
    down = np.einsum("kji,j->ki", path[:, :3, :3], -up)  # gravity in the object frame
    return float(np.max(np.abs(np.cross(centre, down) @ closing)))


def _split_carry(
    builder: PlanBuilder, grasps: list[Grasp], index: int, path: np.ndarray, failures: list[str]
) -> None:
    """Two legs with a put-down on the table between: a regrasp (same robot) or a
    hand-over (another robot). The put-down is the stable pose nearest the carried one at
    a waypoint both legs reach, set down where the carton then is, or where it started or
    ends."""
    reach = _reach(builder, grasps, path)
    first_legs: dict[tuple, Leg | str] = {}
    for (arm_a, grasp_a, last_a), (arm_b, grasp_b, first_b) in _pairs(reach):
        if first_b > last_a:
            continue
        for split, spot in _put_downs(builder, path, first_b, last_a):
            down = interpolate(
                path[split], spot, builder.settings.step_m, builder.settings.step_deg
            )
            key = (arm_a.name, grasp_a.name, split, spot.tobytes())
            if key not in first_legs:
                carried = np.concatenate([path[:split], down])
                first_legs[key] = _split_leg(builder, arm_a, grasp_a, carried, split, down[-1])
                if isinstance(first_legs[key], str):
                    failures.append(first_legs[key])
            first = first_legs[key]
            if isinstance(first, str):
                continue
            second = _second_leg(builder, first, arm_b, grasp_b, path, split, down)
            if isinstance(second, str):
                failures.append(second)
                continue
            builder.emit_leg(
                first, "pick_place", index, f"carry to a put-down, grasp {grasp_a.name}"
            )
            kind = "regrasp" if arm_a is arm_b else "handover"
            builder.emit_leg(second, kind, index, f"{kind} from the table, grasp {grasp_b.name}")
            return
    raise PlanningError(
        f"segment {index} (unconstrained): no robot and grasp can carry the object, and no "
        f"put-down on the table splits it into two feasible legs; tried {len(failures)} ways:"
        + "".join(f"\n  {line}" for line in first_and_last(failures, SHOWN_FAILURES))
    )


def first_and_last(lines: list[str], count: int) -> list[str]:
    """`lines`, or their first and last `count` // 2 around a line saying how many are left
    out: the most promising attempts (grasps from above) and the last (the put-downs)."""
    if len(lines) <= count:
        return lines
    half = count // 2
    return [*lines[:half], f"... {len(lines) - 2 * half} more ...", *lines[-half:]]


def _put_downs(
    builder: PlanBuilder, path: np.ndarray, first: int, last: int
) -> Iterator[tuple[int, np.ndarray]]:
    """Candidate (waypoint, put-down pose) pairs between the waypoints both legs reach."""
    middle, quarter = (first + last) // 2, (last - first) // 4
    plane = builder.plane
    for split in dict.fromkeys((middle, first + quarter, last - quarter)):
        flat = resting_on(path[split], builder.size_m, plane, builder.settings.place_lift_m)
        for spot in (path[split], path[0], path[-1]):
            shift = spot[:3, 3] - path[split][:3, 3]
            moved = flat.copy()
            moved[:3, 3] += shift - plane[:3] * (plane[:3] @ shift)
            yield split, moved


def _split_leg(
    builder: PlanBuilder,
    arm: Arm,
    grasp: Grasp,
    path: np.ndarray,
    split: int,
    put_down: np.ndarray,
) -> Leg | str:
    """A leg of a carry split at waypoint `split`, solved, or the reason it fails; first
    whether the gripper clears the table at the put-down (the object pose `put_down`), from
    the pose alone."""
    try:
        arm.check_gripper_clear(put_down @ grasp.T_object_from_tool, grasp.width_m)
    except WaypointFailure as error:
        return f"split at waypoint {split}: {error.check} at the put-down: {error.detail}"
    try:
        return carry_leg(builder, arm, grasp, path)
    except WaypointFailure as error:
        return f"split at waypoint {split}: {error}"


def _second_leg(
    builder: PlanBuilder,
    first: Leg,
    arm: Arm,
    grasp: Grasp,
    path: np.ndarray,
    split: int,
    down: np.ndarray,
) -> Leg | str:
    """The leg from the put-down at the end of `down` to the end of `path`, by `arm` with
    `grasp`, the first leg's arm where `first` left it."""
    carrier = first.arm.name
    state = builder.states[carrier]
    builder.states[carrier] = RobotState(first.joints_rad[-1], first.samples.commands_m[-1])
    carried = np.concatenate([down[::-1], path[split + 1 :]])
    try:
        return _split_leg(builder, arm, grasp, carried, split, down[-1])
    finally:
        builder.states[carrier] = state


def _reach(builder: PlanBuilder, grasps: list[Grasp], path: np.ndarray) -> list[Reach]:
    """For each arm and grasp: the last waypoint reached from the start and the first from
    which the end is reached (-1 and len(path) when none)."""
    reach = []
    kept = thinned(path, builder.settings.step_m, builder.settings.step_deg)
    for arm in builder.arms:
        for grasp in grasps:
            tools = path[kept] @ grasp.T_object_from_tool
            openings = np.full(len(kept), grasp.width_m)
            last = _reached(arm, tools, openings, forward=True)
            first = _reached(arm, tools, openings, forward=False)
            reach.append(
                (
                    arm,
                    grasp,
                    kept[last] if last >= 0 else -1,
                    kept[first] if first < len(kept) else len(path),
                )
            )
    return reach


def _reached(arm: Arm, tools: np.ndarray, openings: np.ndarray, forward: bool) -> int:
    """How far along `tools` the arm follows from one end: the last index reached going
    forwards (-1 if none), or the first index reached going backwards (len if none)."""
    order = range(len(tools)) if forward else range(len(tools) - 1, -1, -1)
    seed = arm.start_rad
    reached = -1 if forward else len(tools)
    for index in order:
        try:
            solution = arm.solve(tools[index], float(openings[index]), seed)
        except WaypointFailure:
            break
        if reached not in (-1, len(tools)) and np.max(np.abs(arm.arm_joints(solution - seed))) > (
            arm.limits.max_joint_step_rad
        ):
            break
        seed, reached = solution, index
    return reached


def _pairs(reach: list[Reach]) -> Iterator[tuple[tuple, tuple]]:
    """Candidate (first leg, second leg) pairs: grasps square to a face before grasps through
    an edge (they hold the carton's weight under the fingers), then those covering the most
    of the path first."""
    firsts = sorted(
        ((a, g, last) for a, g, last, _ in reach if last >= 0),
        key=lambda c: (c[1].through_edge, -c[2]),
    )
    seconds = sorted(
        ((a, g, first) for a, g, _, first in reach), key=lambda c: (c[1].through_edge, c[2])
    )
    for first in firsts:
        for second in seconds:
            if first[0] is not second[0] or first[1] is not second[1]:
                yield first, second
