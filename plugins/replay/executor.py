"""Executor `pybullet`: replay a plan's joint trajectories in the simulated cell and compare
the carton's motion with the demonstration.

The cell is the simulator's own (workbench.simulation.cell), built from the scene's validated
specs (its [cell], robots, object and calibration marker) with any robot error it models. The
carton is moved by contact forces only: the fingers are coupled by a gear constraint (PyBullet
ignores the URDF's <mimic>) and squeeze it with a bounded force. Poses are compared in the
reference robot's frame.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from workbench.errors import StageInputError
from workbench.framework.stages import Progress
from workbench.geometry import kabsch, matrix_from_pose, transform_from_rotation_translation
from workbench.model import (
    GoalError,
    Operation,
    Plan,
    PosePath,
    ReplayEvent,
    ReplayResult,
    RobotTrajectory,
    Segmentation,
    World,
)
from workbench.scene import Scene
from workbench.simulation.camera import Camera, render
from workbench.simulation.cell import (
    Cell,
    CellConfig,
    CellRobot,
    UnreachableError,
    build_cell,
)
from workbench.simulation.recipe import LightingSpec
from workbench_plugins.replay.handoff import Handoff, blend_pose, handoff_window
from workbench_plugins.replay.limits import LIMIT_MARGIN_RAD, LIMIT_REACHED_RAD, JointLimits
from workbench_plugins.replay.segments import Trace, segment_deviation, shortfalls_of
from workbench_plugins.replay.sensing import CartonSensor
from workbench_plugins.replay.settings import ReplaySettings

PHYSICS_HZ = 240
THROWN_M = 1.0  # a carton centre this far above the table top was thrown by the physics
SNAPSHOT_CAMERA = Camera(
    "snapshot", (1.5, -0.95, 1.5), (0.42, 0.0, 0.82), (0.0, 0.0, 1.0), 45.0, 320, 240
)
SNAPSHOT_LIGHT = LightingSpec((0.4, -0.3, 1.0), 0.6, 0.45, 0.1, False)
CARRY_KINDS = ("pick_place", "regrasp", "handover")
# Carries that take the carton from where an earlier operation of the plan set it down.
REGRASP_KINDS = ("regrasp", "handover")
PUSH_FEEDBACK_PHASES = ("push", "settle")
CARRY_FEEDBACK_PHASES = ("carry", "release")


@dataclass
class Timeline:
    """One robot's commanded joints and gripper opening over time, from all its operations."""

    times_s: np.ndarray
    joints_rad: np.ndarray
    openings_m: np.ndarray

    @classmethod
    def of(cls, operations: list[Operation]) -> Timeline:
        return cls(
            np.concatenate([op.times_s for op in operations]),
            np.concatenate([op.joint_positions_rad for op in operations]),
            np.concatenate([op.gripper_opening_m for op in operations]),
        )

    def at(self, time_s: float) -> tuple[np.ndarray, float]:
        """Commanded joints and opening at a time, linearly interpolated, held at the ends."""
        joints = np.array([np.interp(time_s, self.times_s, column) for column in self.joints_rad.T])
        return joints, float(np.interp(time_s, self.times_s, self.openings_m))


def couple_fingers(cell: Cell, settings: ReplaySettings) -> None:
    """Gear every robot's finger joints to its first one, as its gripper spec couples them
    (in proportion to their travel), and set the contact friction."""
    for robot in cell.robots.values():
        first, *others = robot.kinematics.finger_joints
        spans = np.subtract(
            robot.kinematics.gripper.finger_open, robot.kinematics.gripper.finger_closed
        )
        for joint, span in zip(others, spans[1:], strict=True):
            gear = p.createConstraint(
                robot.body,
                first,
                robot.body,
                joint,
                p.JOINT_GEAR,
                [1, 0, 0],
                [0, 0, 0],
                [0, 0, 0],
                physicsClientId=cell.client,
            )
            ratio = -float(spans[0] / span)
            p.changeConstraint(
                gear, gearRatio=ratio, erp=0.1, maxForce=50, physicsClientId=cell.client
            )
        for finger in robot.kinematics.finger_joints:
            p.changeDynamics(
                robot.body,
                finger,
                lateralFriction=settings.finger_friction,
                physicsClientId=cell.client,
            )
    p.changeDynamics(
        cell.carton, -1, lateralFriction=settings.carton_friction, physicsClientId=cell.client
    )
    p.changeDynamics(
        cell.table, -1, lateralFriction=settings.table_friction, physicsClientId=cell.client
    )


class PoseFeedback:
    """Closed-loop contact. While a push moves the object, or a carry holds it, the cameras'
    view of it (in the robot's reported frame, in which the cameras were calibrated) says how
    the fingers touch it now; the fingers are moved as if rigidly stuck to it, so as to carry it
    part of the way from where it is to where the plan wants it a moment later. A push's
    contact is drawn back towards the planned one each look; a carry keeps its grasp as it
    is. Without `steer` the object is not steered by where it is seen but carried along the
    plan with the grasp as it is: only its pose in the hand is used, which the calibration's
    error does not move. Inverse kinematics gives the commanded joints; a look out of reach
    holds the last command, and so does a push's look whose joints come within the planner's
    margin of a limit (the push pauses where it is; a carry cannot stop in the air, and its
    plan may take a joint to the margin itself). `sensor` says what is seen of the object."""

    def __init__(
        self,
        op: Operation,
        cell: Cell,
        sensor: CartonSensor,
        settings: ReplaySettings,
        T_reported_from_true: np.ndarray,
        limits: JointLimits,
        steer: bool = True,
    ) -> None:
        self.op = op
        self.cell = cell
        self.sensor = sensor
        self.robot = cell.robots[op.robot]
        self.T_reported_from_world = T_reported_from_true @ np.linalg.inv(
            self.robot.T_world_from_robot
        )
        self.settings = settings
        self.limits = limits
        self.pushing = op.kind == "push"
        self.recentre = settings.feedback_recentre if self.pushing else 0.0
        self.gain = settings.feedback_gain if steer else 1.0
        self.lead_s = settings.feedback_lead_s if steer else 0.0
        self.objects = matrix_from_pose(op.object_positions_m, op.object_quaternions_xyzw)
        tools = matrix_from_pose(op.positions_m, op.quaternions_xyzw)
        self.T_object_from_tool = np.linalg.inv(self.objects) @ tools
        hand = self.robot.kinematics.T_robot_from_hand(op.joint_positions_rad[0])
        self.T_tool_from_hand = np.linalg.inv(tools[0]) @ hand
        phases = PUSH_FEEDBACK_PHASES if self.pushing else CARRY_FEEDBACK_PHASES
        touching = np.flatnonzero(np.isin(op.phases, phases))
        self.window = (
            (op.times_s[touching[0] - 1], op.times_s[touching[-1]]) if len(touching) else None
        )

    def active(self, time_s: float) -> bool:
        return self.window is not None and self.window[0] <= time_s <= self.window[1]

    def command(self, time_s: float, seed: np.ndarray) -> np.ndarray:
        """Commanded joints for the fingers' next placement."""
        observed = self.T_reported_from_world @ self.sensor.T_world_from_carton(self.op.robot)
        tool = self.T_reported_from_world @ self.cell.T_world_from_hand(self.op.robot)
        tool = tool @ np.linalg.inv(self.T_tool_from_hand)
        ahead = min(
            int(np.searchsorted(self.op.times_s, time_s + self.lead_s)),
            len(self.op.times_s) - 1,
        )
        contact = blend_pose(
            np.linalg.inv(observed) @ tool,
            self.T_object_from_tool[ahead],
            self.recentre,
        )
        target = blend_pose(observed, self.objects[ahead], self.gain)
        T_hand = target @ contact @ self.T_tool_from_hand
        try:
            joints = self.robot.kinematics.angles_for_hand(T_hand, seed)
        except UnreachableError:
            return seed  # out of reach: hold the last command
        near = self.limits.near(joints, LIMIT_MARGIN_RAD)
        return seed if self.pushing and near.any() else joints


class PyBulletExecutor:
    """The `pybullet` executor."""

    def __init__(self, **settings: float) -> None:
        self.settings = ReplaySettings(**settings)

    def execute(
        self,
        scene: Scene,
        plan: Plan,
        poses: PosePath,
        segmentation: Segmentation,
        progress: Progress,
        world: World | None = None,
    ) -> ReplayResult:
        """Replay `plan` in `world` (None: the carton at the demonstration's first pose);
        grade against the demonstration's goal."""
        config = CellConfig.from_scene(scene)
        with _built_cell(config) as cell, _built_cell(config) as view:
            check_plan_fits(cell, plan)
            start = world or World.starting_at(poses, "reconstruction")
            replay = Replay(cell, plan, start, self.settings, view)
            replay.run(progress)
            sensing = self.settings.feedback_sensing if replay.feedbacks else "none"
            result = replay.result(poses, segmentation)
            return dataclasses.replace(result, feedback_sensing=sensing)


@contextmanager
def _built_cell(config: CellConfig) -> Iterator[Cell]:
    """A cell built in a client of its own, closed and disconnected after."""
    client = p.connect(p.DIRECT)
    try:
        cell = build_cell(config, client)
        try:
            yield cell
        finally:
            cell.close()
    finally:
        p.disconnect(client)


def check_plan_fits(cell: Cell, plan: Plan) -> None:
    """Refuse a plan that moves a robot the simulated cell does not hold, or gives a robot
    another number of joint angles than its URDF has arm joints."""
    for index, op in enumerate(plan.operations):
        where = f"operation {index} ({op.kind}) of the plan"
        if op.robot not in cell.robots:
            raise StageInputError(
                f"{where} moves robot '{op.robot}', which the simulated cell does not hold "
                f"(its robots: {sorted(cell.robots)}); check [cell] robots in scene.toml and "
                "that the plan was made for this scene"
            )
        joints = len(cell.robots[op.robot].kinematics.arm_joints)
        if op.joint_positions_rad.shape[1] != joints:
            raise StageInputError(
                f"{where} gives robot '{op.robot}' {op.joint_positions_rad.shape[1]} joint "
                f"angles per sample, its URDF has {joints} arm joints; check that the plan was "
                "made for this scene's robots"
            )


class Replay:
    """One replay in a built cell: stepping, observing, grading."""

    def __init__(
        self, cell: Cell, plan: Plan, world: World, settings: ReplaySettings, view: Cell
    ) -> None:
        self.cell = cell
        self.view = view  # the same cell in another client, posed like it to render snapshots
        self.plan = plan
        self.settings = settings
        self.T_world_from_ref = cell.robots[plan.reference_robot].T_world_from_robot
        self.table_bounds = p.getAABB(cell.table, physicsClientId=cell.client)  # it never moves
        self.timelines = {
            name: Timeline.of([op for op in plan.operations if op.robot == name])
            for name in plan.robots
            if any(op.robot == name for op in plan.operations)
        }
        self.held: dict[str, np.ndarray] = {}  # each robot's command off the plan
        self.loops: dict[str, PoseFeedback] = {}  # the loop each robot ran at the last step
        self.handoffs: dict[str, Handoff] = {}
        self.events: list[ReplayEvent] = []
        self.times_s: list[float] = []
        self.carton_ref: list[np.ndarray] = []
        self.slip_m = 0.0
        self.segment_slips_m: dict[int, float] = {}  # the largest slip per carried segment
        self.snapshots: list[np.ndarray] = []
        self.sent: dict[str, list[np.ndarray]] = {name: [] for name in self.timelines}
        self.commands_until = 0  # the last step whose commands are kept
        self.snapshot_times_s: list[float] = []
        self.reported_from_true = {
            name: reported_from_true(cell, name, timeline.joints_rad)
            for name, timeline in self.timelines.items()
        }
        self.joint_limits = {name: JointLimits.of(cell, name) for name in cell.robots}
        self.sensor = CartonSensor(
            cell,
            settings.feedback_sensing,
            settings.sensing_seed,
            T_world_from_ref=self.T_world_from_ref,
        )
        self.feedbacks = [  # the operations corrected by what the cameras see of the carton
            PoseFeedback(
                op,
                cell,
                self.sensor,
                settings,
                self.reported_from_true[op.robot],
                self.joint_limits[op.robot],
                op.kind != "pick_place",
            )
            for op in plan.operations
            if (op.kind == "push" and settings.feedback)
            or (op.kind in REGRASP_KINDS and settings.regrasp_feedback)
            or (op.kind == "pick_place" and settings.carry_feedback)
        ]
        couple_fingers(cell, settings)
        p.setTimeStep(1 / PHYSICS_HZ, physicsClientId=cell.client)
        self._place_carton(world)

    def _place_carton(self, world: World) -> None:
        T_ref = matrix_from_pose(world.start_position_m, world.start_quaternion_xyzw)
        self.cell.set_carton_pose(self.T_world_from_ref @ T_ref)
        for name, timeline in self.timelines.items():
            joints, opening = timeline.at(0.0)
            self.cell.reset_robot(name, joints, max(opening, 0.0))

    def run(self, progress: Progress) -> None:
        """Step the physics through the plan and the settling time after it."""
        plan_end_s = max(op.times_s[-1] for op in self.plan.operations)
        steps = _steps_until(plan_end_s + self.settings.settle_s)
        self.commands_until = _steps_until(plan_end_s)  # held from there on
        every = max(round(PHYSICS_HZ / self.settings.sample_hz), 1)
        holds = [(op, window) for op in self.plan.operations if (window := _hold_window(op))]
        snapshot_steps = {0, steps} | {
            round(op.times_s[-1] * PHYSICS_HZ) for op in self.plan.operations
        }
        grip: dict[int, np.ndarray] = {}
        for step in range(steps + 1):
            time_s = step / PHYSICS_HZ
            self.sensor.capture(time_s)
            for name, timeline in self.timelines.items():
                joints, opening = timeline.at(time_s)
                command = self._steered(name, time_s, joints, step % every == 0)
                self.cell.drive_robot(name, command, opening, self.settings.finger_force_n)
                if step <= self.commands_until:
                    self.sent[name].append(np.r_[command, opening])
            p.stepSimulation(physicsClientId=self.cell.client)
            for index, (op, (first_s, last_s)) in enumerate(holds):
                if first_s <= time_s <= last_s:
                    self._watch_grip(index, op, time_s, grip)
            if step % every == 0:
                self.times_s.append(time_s)
                self.carton_ref.append(
                    np.linalg.inv(self.T_world_from_ref) @ self.cell.T_world_from_carton()
                )
                self._watch_robots(time_s)
                self._watch_carton(time_s)
            if step in snapshot_steps:
                self._snapshot(time_s)
            if step % (PHYSICS_HZ * 2) == 0:
                progress("replaying", step, steps)
        progress("replaying", steps, steps)

    def _steered(self, name: str, time_s: float, planned: np.ndarray, look: bool) -> np.ndarray:
        """The robot's command: a feedback loop's while one runs (a new one at each `look`),
        then, after a push's, the hand-off's from where the loop left the fingers
        (`handoff.py`), else the plan's (a carry's loop ends with the fingers open, and the
        plan's retreat lifts them off from its own release pose)."""
        feedback = next(
            (f for f in self.feedbacks if f.op.robot == name and f.active(time_s)), None
        )
        held = self.held.get(name)
        if feedback is not None:
            if look or held is None or name not in self.loops:
                self.held[name] = feedback.command(time_s, planned if held is None else held)
            self.loops[name] = feedback
            return self.held[name]
        if (ended := self.loops.pop(name, None)) is not None and ended.pushing:
            window = handoff_window(ended.op, self.plan)
            kinematics = self.cell.robots[name].kinematics
            self.handoffs[name] = Handoff.after(kinematics, held, planned, window)
        handoff = self.handoffs.get(name)
        if handoff is None or not handoff.active(time_s):
            self.held.pop(name, None)
            return planned
        if look or held is None:
            self.held[name] = handoff.command(time_s, planned, planned if held is None else held)
        return self.held[name]

    def _snapshot(self, time_s: float) -> None:
        """Render the cell as it stands, markers in place, from the view: moving the markers
        in the simulated cell itself (even restored after) reorders its collision pairs and
        nudges the contact solver."""
        self.view.pose_like(self.cell)
        rgb, _ = render(SNAPSHOT_CAMERA, SNAPSHOT_LIGHT, self.view.client)
        self.snapshots.append(rgb)
        self.snapshot_times_s.append(time_s)

    def _watch_grip(self, index: int, op: Operation, time_s: float, grip: dict) -> None:
        """While a carry holds the carton, track its motion relative to the hand (slip) and
        whether the fingers still touch it."""
        relative = (
            np.linalg.inv(self.cell.T_world_from_hand(op.robot)) @ self.cell.T_world_from_carton()
        )
        if index not in grip:
            grip[index] = relative
            return
        slip_m = float(np.linalg.norm(relative[:3, 3] - grip[index][:3, 3]))
        self.slip_m = max(self.slip_m, slip_m)
        if op.segment is not None:
            self.segment_slips_m[op.segment] = max(
                self.segment_slips_m.get(op.segment, 0.0), slip_m
            )
        robot = self.cell.robots[op.robot]
        touching = p.getContactPoints(
            robot.body, self.cell.carton, physicsClientId=self.cell.client
        )
        if not touching and not any(
            e.kind == "contact lost" and e.robot == op.robot for e in self.events
        ):
            self.events.append(ReplayEvent(time_s, "contact lost", op.robot, op.description))

    def _watch_robots(self, time_s: float) -> None:
        """Record the first table collision and joint-limit hit of each robot."""
        for name, robot in self.cell.robots.items():
            contacts = p.getContactPoints(
                robot.body, self.cell.table, physicsClientId=self.cell.client
            )
            if any(c[3] not in robot.kinematics.fixed_links for c in contacts):
                self._event_once(time_s, "table collision", name, "a robot link touches the table")
            limits = self.joint_limits[name]
            states = p.getJointStates(robot.body, limits.joints, physicsClientId=self.cell.client)
            angles = np.array([state[0] for state in states])
            reached = limits.near(angles, LIMIT_REACHED_RAD)
            for joint_name, near in zip(limits.names, reached, strict=True):
                if near:
                    self._event_once(time_s, "joint limit", name, joint_name)

    def _watch_carton(self, time_s: float) -> None:
        """Record the carton leaving the table: fallen off it, or thrown by the physics (its
        centre beside the table's top or more than `THROWN_M` above it)."""
        low, high = self.table_bounds
        centre = self.cell.T_world_from_carton()[:3, 3]
        beside = np.any(centre[:2] < np.array(low[:2])) or np.any(centre[:2] > np.array(high[:2]))
        off = beside or not high[2] - 0.01 < centre[2] < high[2] + THROWN_M
        if off and not any(event.kind == "off the table" for event in self.events):
            where = ", ".join(f"{value:.2f}" for value in centre)
            detail = f"the carton's centre at ({where}) m, world frame"
            self.events.append(ReplayEvent(time_s, "off the table", self._robot_at(time_s), detail))

    def _robot_at(self, time_s: float) -> str:
        """The robot of the operation running at `time_s` (the last one after the plan)."""
        running = [op for op in self.plan.operations if op.times_s[0] <= time_s]
        return (running or self.plan.operations)[-1].robot

    def _event_once(self, time_s: float, kind: str, robot: str, detail: str) -> None:
        if not any(e.kind == kind and e.robot == robot and e.detail == detail for e in self.events):
            self.events.append(ReplayEvent(time_s, kind, robot, detail))

    def _uncalibrated_error_m(self) -> float:
        """The largest distance between where a robot's hand truly is and where it reports
        it, over the samples of every operation that touches the object."""
        worst = 0.0
        for op in self.plan.operations:
            if op.kind in CARRY_KINDS or op.kind == "push":
                true, reported = _hand_points(self.cell.robots[op.robot], op.joint_positions_rad)
                worst = max(worst, float(np.max(np.linalg.norm(true - reported, axis=1))))
        return worst

    def _seen_from_true(self) -> np.ndarray:
        """The map from the reference robot's true base frame into the frame the demonstration
        was reconstructed in (its reported frame, in which the cameras were calibrated), as
        fitted over its commanded joints; identity when it does not move."""
        return self.reported_from_true.get(self.plan.reference_robot, np.eye(4))

    def result(self, poses: PosePath, segmentation: Segmentation) -> ReplayResult:
        """Goal errors, deviations and end pose errors per segment, the segments whose end pose
        was not reached, events and the replayed path."""
        final = self.carton_ref[-1]
        errors = [GoalError.of_final("reconstructed", final, poses)]
        path = _pose_path(np.array(self.times_s), np.array(self.carton_ref))
        seen = path.transformed(self._seen_from_true())
        deviations = [
            segment_deviation(index, segment, poses, path, self.plan, seen)
            for index, segment in enumerate(segmentation.segments)
            if segment.kind != "rest"
        ]
        trace = Trace(self.plan, poses, seen, self.events, self.segment_slips_m)
        shortfalls = shortfalls_of(
            deviations,
            segmentation.segments,
            trace,
            self.settings.segment_tolerance_mm / 1000,
            self.settings.segment_tolerance_deg,
        )
        return ReplayResult(
            demo=self.plan.operations[0].demo,
            goal_errors=errors,
            segment_deviations=deviations,
            events=self.events,
            max_slip_m=self.slip_m,
            uncalibrated_error_m=self._uncalibrated_error_m(),
            feedback_used=bool(self.feedbacks),
            path=path,
            snapshot_times_s=np.array(self.snapshot_times_s),
            snapshots=np.array(self.snapshots),
            shortfalls=shortfalls,
            commands=self._commands(),
        )

    def _commands(self) -> dict[str, RobotTrajectory]:
        """Each robot's commands, step by step until the plan's end (the last held after it)."""
        times_s = np.arange(self.commands_until + 1) / PHYSICS_HZ
        return {
            name: RobotTrajectory.commanded(
                name,
                self.joint_limits[name].names,
                times_s,
                np.array(rows),
            )
            for name, rows in self.sent.items()
        }


def _steps_until(time_s: float) -> int:
    """The physics steps to reach `time_s`, counted as the replay of a commands CSV counts
    them from its last row's time: rounded to 1e-6 of a step first, so that k steps' time
    counts as k steps."""
    return int(np.ceil(round(time_s * PHYSICS_HZ, 6)))


def _hold_window(op: Operation) -> tuple[float, float] | None:
    """When a carry holds the carton: from the gripper's closing to its last closed sample
    before it opens; None for operations that hold nothing."""
    closed = op.times_s[op.gripper_opening_m <= 0.0]
    if op.kind not in CARRY_KINDS or len(closed) < 2:
        return None
    return float(closed[0]), float(closed[-2])


def reported_from_true(cell: Cell, name: str, commanded_rad: np.ndarray) -> np.ndarray:
    """The rigid transform that best maps where a robot's hand truly is (its joints off by
    the cell's offsets) onto where the robot reports it, over the commanded joint vectors: the
    frame the cameras were calibrated in, as seen from the true robot base."""
    robot = cell.robots[name]
    true, reported = _hand_points(robot, commanded_rad)
    rotation, translation = kabsch(true, reported)
    return transform_from_rotation_translation(rotation, translation)


def _hand_points(robot: CellRobot, commanded_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hand-link positions [K, 3], true and reported, for commanded joint vectors."""
    samples = commanded_rad[:: max(len(commanded_rad) // 60, 1)]
    true = np.array(
        [robot.kinematics.T_robot_from_hand(robot.true_angles(q))[:3, 3] for q in samples]
    )
    reported = np.array([robot.kinematics.T_robot_from_hand(q)[:3, 3] for q in samples])
    return true, reported


def _pose_path(times_s: np.ndarray, transforms: np.ndarray) -> PosePath:
    return PosePath(
        np.arange(len(times_s)),
        times_s,
        transforms[:, :3, 3],
        Rotation.from_matrix(transforms[:, :3, :3]).as_quat(),
        np.ones(len(times_s), bool),
    )
