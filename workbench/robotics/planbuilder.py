"""The plan builder: a demonstration's moving segments turned into robot operations one after
another, keeping each robot's state. Constrained segments become pushes
(`workbench.robotics.pushes`), unconstrained ones pick-and-place by a pluggable `Carrier`
(default the box grasps with regrasps and hand-overs, `workbench.robotics.pickplace`), with
transit motions between them. See docs/planning.md.

A planner composes it through its public operations: `transit_to`, `straight`, `solve`,
`emit_leg` and `emit_first` build, solve and append legs; `arm_order` says which arm to try
first; `finish` returns the plan. `plan_demonstration` runs the whole of it for one
demonstration.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from typing import Protocol

import numpy as np
import pybullet as p

from workbench.errors import PlanningError
from workbench.framework.stages import Progress
from workbench.geometry import pose_from_matrix
from workbench.model import (
    Calibration,
    MarkerPath,
    Operation,
    Plan,
    PosePath,
    Segment,
    Segmentation,
)
from workbench.model.plan import Carry
from workbench.robotics.arm import Arm, WaypointFailure
from workbench.robotics.gripper import gripper_from_urdf
from workbench.robotics.kinematics import load_robot, tool_pose
from workbench.robotics.legs import Attempt, Leg, RobotState, Samples, durations, joint_steps
from workbench.robotics.pickplace import GraspCarrier
from workbench.robotics.poses import interpolate, mean_transform
from workbench.robotics.pushes import push
from workbench.robotics.settings import Limits, Settings
from workbench.scene import Scene


class Carrier(Protocol):
    """How the builder carries the object along an unconstrained segment: emits the legs
    (`PlanBuilder.emit_leg` or `emit_first`) or raises PlanningError."""

    def pick_place(self, builder: PlanBuilder, index: int, path: np.ndarray) -> None: ...


class PlanBuilder:
    """Builds the operations one after another, keeping each robot's state.

    `arms` are the calibrated robots (the reference one first), `size_m` the box's extents,
    `plane` the table (its normal towards the object), `demo` the demonstration planned for;
    `carrier` carries the unconstrained segments (default `GraspCarrier`). A carrier that
    follows the demonstrator's hand records the carries it followed in `carries`.
    """

    def __init__(
        self,
        arms: list[Arm],
        settings: Settings,
        size_m: np.ndarray,
        plane: np.ndarray,
        demo: str,
        carrier: Carrier | None = None,
    ) -> None:
        self.arms = arms
        self.settings = settings
        self.size_m = size_m
        self.plane = plane
        self.demo = demo
        self.carrier = GraspCarrier() if carrier is None else carrier
        self.states = {
            arm.name: RobotState(arm.start_rad, arm.gripper.max_opening_m) for arm in arms
        }
        self.operations: list[Operation] = []
        self.carries: list[Carry] = []
        self.time_s = 0.0
        self.active: Arm | None = None
        self.object_pose = np.eye(4)

    # -- operations -------------------------------------------------------------------------

    def segment(self, index: int, segment: Segment, path: np.ndarray) -> None:
        """Plan one moving segment along `path` (object poses [K, 4, 4], reference frame)."""
        if segment.kind == "constrained":
            push(self, index, path)
        else:
            self.carrier.pick_place(self, index, path)

    def finish(self, reference_robot: str) -> Plan:
        """The plan: every robot that moved returns to its start posture."""
        for arm in self.arms:
            moved = any(op.robot == arm.name for op in self.operations)
            if moved and not np.array_equal(self.states[arm.name].joints_rad, arm.start_rad):
                self._park(arm)
        robots = sorted({op.robot for op in self.operations} | {reference_robot})
        return Plan(reference_robot, robots, self.operations, self.demo, list(self.carries))

    # -- building legs ----------------------------------------------------------------------

    def transit_to(
        self, arm: Arm, target: np.ndarray, opening_m: float, object_pose: np.ndarray
    ) -> Samples:
        """The start of a leg: from the arm's current pose straight up to the safe height (or
        as far as the arm goes straight, `_lift`), in joint space to above `target` (checked
        against the table and the object standing at `object_pose` on the way), and straight
        down to it, the gripper opened to `opening_m`."""
        s = self.settings
        state = self.states[arm.name]
        current = arm.T_ref_from_robot @ tool_pose(arm.robot, state.joints_rad)
        lift = interpolate(current, self._at_safe_height(current), s.step_m, s.step_deg)
        lift_joints = self._lift(arm, lift, opening_m, state.joints_rad)
        lifted, lift = len(lift_joints) == len(lift), lift[: len(lift_joints)]
        over, swing = self._swing(arm, target, opening_m, lift_joints[-1], object_pose, len(lift))
        descent = interpolate(over, target, s.step_m, s.step_deg)
        swing, descent_joints = self._descent(arm, descent, opening_m, swing, object_pose)
        if not lifted:  # a swing from below the safe height: checked against the table too
            for index, joints in enumerate(swing):
                try:
                    arm.clear_of_table(joints, opening_m)
                except WaypointFailure as failure:
                    failure.waypoint, failure.phase = len(lift) + index, "transit swing"
                    raise
        swing_poses = np.array([arm.T_ref_from_robot @ tool_pose(arm.robot, q) for q in swing])
        samples = Samples(object_pose, phase="transit lift")
        samples.add(lift[:1], state.opening_m, state.opening_m, np.zeros(1), None, lift_joints[:1])
        samples.hold(opening_m, opening_m, s.gripper_s if opening_m != state.opening_m else 0.0)
        timing = durations(lift, s.transit_speed_m_s, s.turn_speed_deg_s)
        samples.add(lift[1:], opening_m, opening_m, timing[1:], None, lift_joints[1:])
        swing_s = np.maximum(
            durations(np.concatenate([lift[-1:], swing_poses]), s.transit_speed_m_s, 1e9)[1:],
            s.joint_step_rad / s.joint_speed_rad_s,
        )
        samples.phase = "transit swing"
        samples.add(swing_poses, opening_m, opening_m, swing_s, None, swing)
        samples.phase = "transit descent"
        timing = durations(descent, s.transit_speed_m_s, s.turn_speed_deg_s)
        samples.add(descent[1:], opening_m, opening_m, timing[1:], None, descent_joints[1:])
        return samples

    def _lift(
        self, arm: Arm, lift: np.ndarray, opening_m: float, start_rad: np.ndarray
    ) -> np.ndarray:
        """The joints of the straight lift to the safe height, or of as much of it as the arm
        can follow when it cannot go all the way (a joint at its limit, the posture flipping,
        the pose out of reach on the way up): the swing then starts lower."""
        openings = np.full(len(lift), opening_m)
        try:
            return arm.follow(lift, openings, start_rad)
        except WaypointFailure as failure:
            if failure.waypoint < 2:  # not one step up
                raise
            return arm.follow(lift[: failure.waypoint], openings[: failure.waypoint], start_rad)

    def _descent(
        self,
        arm: Arm,
        descent: np.ndarray,
        opening_m: float,
        swing: np.ndarray,
        object_pose: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The swing and the joints of the straight descent that follows it: solved downwards
        from the swing's end; where that fails (a posture flip, a joint limit on the way), solved
        upwards from a posture at the bottom, the swing then ending where that posture's
        descent begins. The first failure is raised when neither works."""
        openings = np.full(len(descent), opening_m)
        try:
            return swing, arm.follow(descent, openings, swing[-1])
        except WaypointFailure as failure:
            try:
                bottom = arm.nearest_solution(descent[-1], opening_m, [swing[-1], arm.start_rad])
                upwards = arm.follow(descent[::-1], openings, bottom)[::-1]
                swing = joint_steps(swing[0], upwards[0], self.settings.joint_step_rad)
                self._check_clear(arm, swing, opening_m, object_pose)
            except WaypointFailure:
                raise failure from None
            return swing, upwards

    def straight(
        self,
        samples: Samples,
        phase: str,
        target: np.ndarray,
        command_m: float,
        opening_m: float,
        speed_m_s: float,
    ) -> None:
        """Add a straight-line move in `phase` from the last sample to `target`."""
        poses = interpolate(samples.last, target, self.settings.step_m, self.settings.step_deg)
        samples.phase = phase
        timing = durations(poses, speed_m_s, self.settings.turn_speed_deg_s)
        samples.add(poses[1:], command_m, opening_m, timing[1:])

    def solve(self, arm: Arm, samples: Samples) -> Leg:
        """Joints for every sample, from the arm's current state; a WaypointFailure names the
        phase of the waypoint that failed."""
        seed = self.states[arm.name].joints_rad
        try:
            joints = arm.follow(
                np.array(samples.poses), np.array(samples.openings_m), seed, samples.hints
            )
        except WaypointFailure as error:
            error.phase = samples.phases[error.waypoint]
            raise
        return Leg(arm, samples, joints)

    # -- appending legs ---------------------------------------------------------------------

    def emit_leg(self, leg: Leg, kind: str, segment: int | None, description: str) -> None:
        """Append the leg as an operation at the current time; the arm's state follows it. An
        operation of another arm than the last one's first parks that one."""
        if self.active is not None and self.active is not leg.arm and kind != "transit":
            self._park(self.active)
        arm, samples = leg.arm, leg.samples
        times = self.time_s + np.cumsum(samples.durations_s)
        tools = np.array([arm.T_robot_from_ref @ pose for pose in samples.poses])
        objects = np.array([arm.T_robot_from_ref @ pose for pose in samples.objects])
        positions, quaternions = pose_from_matrix(tools)
        object_positions, object_quaternions = pose_from_matrix(objects)
        self.operations.append(
            Operation(
                kind=kind,
                robot=arm.name,
                demo=self.demo,
                segment=segment,
                description=description,
                times_s=times,
                positions_m=positions,
                quaternions_xyzw=quaternions,
                joint_positions_rad=np.array([arm.arm_joints(j) for j in leg.joints_rad]),
                gripper_opening_m=np.array(samples.commands_m),
                object_positions_m=object_positions,
                object_quaternions_xyzw=object_quaternions,
                phases=list(samples.phases),
            )
        )
        self.time_s = float(times[-1])
        self.states[arm.name] = RobotState(leg.joints_rad[-1], samples.commands_m[-1])
        self.object_pose = samples.object_pose
        self.active = arm if kind != "transit" else self.active

    def emit_first(
        self, attempts: Iterable[Attempt], kind: str, segment: int, failures: list[str]
    ) -> bool:
        """Emit the leg of the first attempt that solves (attempts are solved in order, each
        only once the ones before it failed); each failure is added to `failures` as
        "label: reason". False when none solves."""
        for attempt in attempts:
            try:
                leg = attempt.solve()
            except WaypointFailure as error:
                failures.append(f"{attempt.label}: {error}")
                continue
            self.emit_leg(leg, kind, segment, attempt.description)
            return True
        return False

    def arm_order(self) -> list[Arm]:
        """The arm that moved last first (no needless hand-over), then the others in order."""
        return sorted(self.arms, key=lambda arm: arm is not self.active)

    # -- transits ---------------------------------------------------------------------------

    def _swing(
        self,
        arm: Arm,
        target: np.ndarray,
        opening_m: float,
        start_rad: np.ndarray,
        object_pose: np.ndarray,
        waypoint: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        """A joint-space swing from `start_rad` to a pose above `target`: the pose and the
        swing's joint vectors. Lower heights are tried when the safe height is out of reach;
        the gripper must keep clear of the table and the object all the way."""
        s = self.settings
        failure = None
        for clearance_m in np.linspace(s.safe_height_m, s.limits.table_margin_m * 2, 5):
            over = self._at_safe_height(target, clearance_m)
            try:
                joints = arm.nearest_solution(over, opening_m, [start_rad, arm.start_rad])
                swing = joint_steps(start_rad, joints, s.joint_step_rad)
                self._check_clear(arm, swing, opening_m, object_pose)
                return over, swing
            except WaypointFailure as error:
                failure = failure or error
        failure.waypoint, failure.phase = waypoint, "transit above the next contact"
        raise failure

    def _check_clear(
        self, arm: Arm, joints: np.ndarray, opening_m: float, object_pose: np.ndarray
    ) -> None:
        """Raise WaypointFailure when the gripper comes within the table margin of the object
        at any of the joint vectors."""
        margin = self.settings.limits.table_margin_m
        inverse = np.linalg.inv(object_pose)
        for index, q in enumerate(joints):
            T_object_from_tool = inverse @ arm.T_ref_from_robot @ tool_pose(arm.robot, q)
            points = arm.gripper.points(opening_m) @ T_object_from_tool[:3, :3].T
            points += T_object_from_tool[:3, 3]
            inside = np.all(np.abs(points) < self.size_m / 2 + margin, axis=1)
            if np.any(inside):
                raise WaypointFailure(
                    "object collision", "the gripper sweeps through the object", index
                )

    def _at_safe_height(
        self, T_ref_from_tool: np.ndarray, clearance_m: float | None = None
    ) -> np.ndarray:
        """The pose moved along the table normal to `clearance_m` (default the safe height)
        above the object's largest extent."""
        up = self.plane[:3]
        height = T_ref_from_tool[:3, 3] @ up + self.plane[3]
        clearance = self.settings.safe_height_m if clearance_m is None else clearance_m
        wanted = float(np.max(self.size_m)) + clearance
        moved = T_ref_from_tool.copy()
        moved[:3, 3] += up * max(wanted - height, 0.0)
        return moved

    def _park(self, arm: Arm) -> None:
        """Lift to the safe height and return to the start posture in joint space."""
        s = self.settings
        state = self.states[arm.name]
        current = arm.T_ref_from_robot @ tool_pose(arm.robot, state.joints_rad)
        lift = interpolate(current, self._at_safe_height(current), s.step_m, s.step_deg)
        samples = Samples(self.object_pose)
        samples.add(
            lift,
            state.opening_m,
            state.opening_m,
            durations(lift, s.transit_speed_m_s, s.turn_speed_deg_s),
        )
        try:
            joints = arm.follow(lift, np.full(len(lift), state.opening_m), state.joints_rad)
        except WaypointFailure as error:
            raise PlanningError(
                f"robot '{arm.name}' cannot lift to the safe height to return to its start "
                f"posture after its last operation: {error}; lower the planner's safe_height_m "
                "or demonstrate within the robot's reach"
            ) from None
        home = joint_steps(joints[-1], arm.start_rad, s.joint_step_rad)
        home_poses = np.array([arm.T_ref_from_robot @ tool_pose(arm.robot, j) for j in home])
        samples.add(
            home_poses,
            state.opening_m,
            state.opening_m,
            np.full(len(home), s.joint_step_rad / s.joint_speed_rad_s),
            None,
            home,
        )
        self.emit_leg(
            Leg(arm, samples, np.vstack([joints, home])),
            "transit",
            None,
            "return to the start posture",
        )


CarrierOf = Callable[[Scene, str, np.ndarray, Segmentation, MarkerPath | None], Carrier]
"""A planner's carrier for one demonstration from the scene, the demonstration's name, its
object poses [F, 4, 4], its segmentation and its markers (when the planner takes them)."""


class SettingsPlanner:
    """The base of a planner whose parameters are the builder's `Settings` (the stage
    parameters `workbench.robotics.settings.PARAMETERS`), kept as `settings`; it carries
    the unconstrained segments by the carrier `carrier_of` gives (None: the box grasps,
    `GraspCarrier`)."""

    carrier_of: CarrierOf | None = None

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
        """Plan every moving segment of one demonstration in order, along its object poses
        with gaps filled."""
        check_rests_seen(poses, segmentation)
        objects = poses.filled().matrices()
        carrier = None
        if self.carrier_of is not None:
            carrier = self.carrier_of(scene, demo, objects, segmentation, markers)
        return plan_demonstration(
            scene, calibration, demo, objects, segmentation, self.settings, progress, carrier
        )


def plan_demonstration(
    scene: Scene,
    calibration: Calibration,
    demo: str,
    objects: np.ndarray,
    segmentation: Segmentation,
    settings: Settings,
    progress: Progress,
    carrier: Carrier | None = None,
) -> Plan:
    """The plan of one demonstration whose object poses are `objects` [F, 4, 4] (every frame,
    gaps filled: `PosePath.filled().matrices()`), built against its table plane with the
    calibrated robots; `carrier` as for `PlanBuilder`."""
    plane = table_plane(segmentation, objects)
    with planning_arms(scene, calibration, plane, settings.limits) as arms:
        size_m = np.array(scene.object.size_m)
        builder = PlanBuilder(arms, settings, size_m, plane, demo, carrier)
        return plan_segments(builder, objects, segmentation, calibration, progress)


def plan_segments(
    builder: PlanBuilder,
    objects: np.ndarray,
    segmentation: Segmentation,
    calibration: Calibration,
    progress: Progress,
) -> Plan:
    """Plan every moving segment of a demonstration in order (object poses [F, 4, 4]) and
    finish the plan in the calibration's reference frame."""
    moving = [i for i, s in enumerate(segmentation.segments) if s.kind != "rest"]
    if not moving:
        raise PlanningError(
            f"every segment of demonstration '{builder.demo}' is a rest: the object never "
            "moves, so there is nothing to plan; check the object's path (poses.csv) and its "
            "segments (segments.json)"
        )
    for done, index in enumerate(moving):
        progress(f"planning {builder.demo}", done, len(moving))
        path = segment_path(objects, segmentation.segments, index)
        builder.segment(index, segmentation.segments[index], path)
    progress(f"planning {builder.demo}", len(moving), len(moving))
    return builder.finish(calibration.reference_robot)


def check_rests_seen(poses: PosePath, segmentation: Segmentation) -> None:
    """Raise PlanningError when a rest has no pose at all: where the object then stands is
    unknown, and the path filled across it would hold the last pose seen, mid-motion."""
    for index, segment in enumerate(segmentation.segments):
        if segment.kind != "rest" or poses.valid[segment.start : segment.end + 1].any():
            continue
        seen = np.flatnonzero(poses.valid[: segment.start])
        last = f"frame {seen[-1]}" if len(seen) else "no frame before it"
        raise PlanningError(
            f"segment {index} (rest, frames {segment.start}-{segment.end}): the object has no "
            f"pose in any of its frames (last seen: {last}), so where it stands is unknown; "
            "check that three of its markers are seen by two cameras there (the tracker's "
            "tracks.npz, the reconstructor's poses.csv)"
        )


def table_plane(segmentation: Segmentation, objects: np.ndarray) -> np.ndarray:
    """The support plane the object rests on, its normal turned towards the object."""
    if len(segmentation.support_planes) == 0:
        raise PlanningError("segmentation found no support plane (the table) to plan against")
    plane = np.array(segmentation.support_planes[0], float)
    if np.median(objects[:, :3, 3] @ plane[:3] + plane[3]) < 0:
        plane = -plane
    return plane


def segment_path(objects: np.ndarray, segments: Sequence[Segment], index: int) -> np.ndarray:
    """The object poses of one segment, starting and ending at the mean pose of the rests
    around it where there are rests (the best estimate of where the object stands)."""
    segment = segments[index]
    path = objects[segment.start : segment.end + 1]
    if index > 0 and segments[index - 1].kind == "rest":
        before = segments[index - 1]
        path = np.concatenate([[mean_transform(objects[before.start : before.end + 1])], path])
    if index + 1 < len(segments) and segments[index + 1].kind == "rest":
        after = segments[index + 1]
        path = np.concatenate([path, [mean_transform(objects[after.start : after.end + 1])]])
    return path


@contextmanager
def planning_arms(
    scene: Scene, calibration: Calibration, plane: np.ndarray, limits: Limits
) -> Iterator[list[Arm]]:
    """The calibrated robots, each with the gripper its URDF describes, loaded into a private
    PyBullet client; the reference one first."""
    missing = [name for name in scene.robots if name not in calibration.robots]
    if missing:
        raise PlanningError(f"robots {missing} have no calibrated frame in calibration.json")
    names = [scene.reference_robot] + [n for n in scene.robots if n != scene.reference_robot]
    client = p.connect(p.DIRECT)
    try:
        yield [
            Arm(
                name,
                load_robot(client, scene.robots[name].urdf, scene.robots[name].gripper),
                calibration.robots[name].T_ref_from_robot,
                gripper_from_urdf(scene.robots[name].urdf, scene.robots[name].gripper),
                plane,
                limits,
            )
            for name in names
        ]
    finally:
        p.disconnect(client)
