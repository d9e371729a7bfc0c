"""Planner `pick-push`: constrained segments become pushes, unconstrained ones pick-and-place,
with transit motions between them, regrasps and hand-overs through the table where one grasp or
one robot cannot do a whole segment. See docs/planning.md.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from workbench.errors import PlanningError
from workbench.framework.stages import Progress
from workbench.geometry import transform_from_rotation_translation
from workbench.model import Calibration, Operation, Plan, Segment, Segmentation
from workbench.robotics.arm import Arm, WaypointFailure
from workbench.robotics.gripper import Grasp, box_grasps, gripper_from_urdf
from workbench.robotics.kinematics import load_robot, tool_pose
from workbench.robotics.poses import (
    interpolate,
    mean_transform,
    resting_on,
    thinned,
)
from workbench.robotics.settings import Limits, Settings
from workbench.scene import Scene


@dataclass
class Samples:
    """A gripper motion being built: tool poses (reference frame), commanded openings, the
    opening the fingers really take (for collision checks), durations from the previous
    sample, and where the object stands meanwhile (`object_pose` until told otherwise)."""

    object_pose: np.ndarray
    poses: list[np.ndarray] = field(default_factory=list)
    commands_m: list[float] = field(default_factory=list)
    openings_m: list[float] = field(default_factory=list)
    durations_s: list[float] = field(default_factory=list)
    objects: list[np.ndarray] = field(default_factory=list)
    hints: list[np.ndarray | None] = field(default_factory=list)
    phases: list[str] = field(default_factory=list)
    phase: str = "transit"

    def add(
        self,
        poses: np.ndarray,
        command_m: float | np.ndarray,
        opening_m: float | np.ndarray,
        durations_s: np.ndarray,
        objects: np.ndarray | None = None,
        hints: np.ndarray | None = None,
    ) -> None:
        """Add poses [K, 4, 4] in the current phase; openings are one for all or one each."""
        if len(poses) == 0:
            return
        objects = np.repeat(self.object_pose[None], len(poses), 0) if objects is None else objects
        hints = [None] * len(poses) if hints is None else list(hints)
        commands = np.broadcast_to(command_m, len(poses)).tolist()
        openings = np.broadcast_to(opening_m, len(poses)).tolist()
        self.poses += list(poses)
        self.commands_m += commands
        self.openings_m += openings
        self.durations_s += [float(duration) for duration in durations_s]
        self.objects += list(objects)
        self.hints += hints
        self.phases += [self.phase] * len(poses)
        self.object_pose = objects[-1]

    def hold(self, command_m: float, opening_m: float, duration_s: float) -> None:
        """Stay at the last pose while the gripper moves to a new opening."""
        hint = None if self.hints[-1] is None else np.array([self.hints[-1]])
        self.add(
            np.array([self.poses[-1]]), command_m, opening_m, np.array([duration_s]), None, hint
        )

    @property
    def last(self) -> np.ndarray:
        return self.poses[-1]


@dataclass
class RobotState:
    """Where a robot stands while the plan is built."""

    joints_rad: np.ndarray
    opening_m: float


def durations(poses: np.ndarray, speed_m_s: float, turn_deg_s: float) -> np.ndarray:
    """Time [K] to reach each pose from the previous one (0 for the first) at the given
    speeds."""
    moved = np.r_[0.0, np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)]
    relative = np.einsum("kji,kjl->kil", poses[:-1, :3, :3], poses[1:, :3, :3])
    turned = (
        np.r_[0.0, np.degrees(Rotation.from_matrix(relative).magnitude())]
        if len(poses) > 1
        else np.zeros(1)
    )
    return np.maximum(moved / speed_m_s, turned / turn_deg_s)


def _motion_directions(path: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Unit directions [K - 1, 3] of the object's steps along the table, each in the object
    frame at its start."""
    steps = np.diff(path[:, :3, 3], axis=0)
    motion = np.einsum("kji,kj->ki", path[:-1, :3, :3], steps)
    motion -= np.outer(motion @ up, up)
    return motion / np.maximum(np.linalg.norm(motion, axis=1), 1e-12)[:, None]


def _length(path: np.ndarray, stroke: tuple[int, int, list]) -> float:
    """How far the object moves over a stroke (straight line)."""
    return float(np.linalg.norm(path[stroke[1], :3, 3] - path[stroke[0], :3, 3]))


def _same_faces(first: list[np.ndarray], second: list[np.ndarray]) -> bool:
    return len(first) == len(second) and all(
        any(np.array_equal(a, b) for b in second) for a in first
    )


def _face_name(normal: np.ndarray) -> str:
    axis = int(np.argmax(np.abs(normal)))
    return ("+" if normal[axis] > 0 else "-") + "xyz"[axis]


def joint_steps(start_rad: np.ndarray, end_rad: np.ndarray, step_rad: float) -> np.ndarray:
    """Joint vectors from `start_rad` (excluded) to `end_rad` (included), at most `step_rad`
    apart in every joint."""
    count = max(int(np.ceil(np.max(np.abs(end_rad - start_rad)) / step_rad)), 1)
    return np.linspace(start_rad, end_rad, count + 1)[1:]


def offset_along(T: np.ndarray, axis: int, distance_m: float) -> np.ndarray:
    """A pose moved `distance_m` along its own axis (0 x, 1 y, 2 z)."""
    moved = T.copy()
    moved[:3, 3] += T[:3, axis] * distance_m
    return moved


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
    for done, index in enumerate(moving):
        progress(f"planning {builder.demo}", done, len(moving))
        path = segment_path(objects, segmentation.segments, index)
        builder.segment(index, segmentation.segments[index], path)
    progress(f"planning {builder.demo}", len(moving), len(moving))
    return builder.finish(calibration.reference_robot)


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
                load_robot(client, scene.robots[name].urdf),
                calibration.robots[name].T_ref_from_robot,
                gripper_from_urdf(scene.robots[name].urdf),
                plane,
                limits,
            )
            for name in names
        ]
    finally:
        p.disconnect(client)


@dataclass
class Leg:
    """A candidate motion of one arm, solved: its samples and joints."""

    arm: Arm
    samples: Samples
    joints_rad: np.ndarray


class PlanBuilder:
    """Builds the operations one after another, keeping each robot's state."""

    def __init__(
        self, arms: list[Arm], settings: Settings, size_m: np.ndarray, plane: np.ndarray, demo: str
    ) -> None:
        self.arms = arms
        self.settings = settings
        self.size_m = size_m
        self.plane = plane
        self.demo = demo
        self.grasps = box_grasps(
            size_m, arms[0].gripper, settings.grasp_clearance_m, settings.grasp_depth_m
        )
        self.states = {
            arm.name: RobotState(arm.start_rad, arm.gripper.max_opening_m) for arm in arms
        }
        self.operations: list[Operation] = []
        self.time_s = 0.0
        self.active: Arm | None = None
        self.object_pose = np.eye(4)

    # -- operations -------------------------------------------------------------------------

    def segment(self, index: int, segment: Segment, path: np.ndarray) -> None:
        """Plan one moving segment."""
        if segment.kind == "constrained":
            self._push(index, path)
        else:
            self._pick_place(index, path)

    def finish(self, reference_robot: str) -> Plan:
        """The plan: every robot that moved returns to its start posture."""
        for arm in self.arms:
            moved = any(op.robot == arm.name for op in self.operations)
            if moved and not np.array_equal(self.states[arm.name].joints_rad, arm.start_rad):
                self._park(arm)
        robots = sorted({op.robot for op in self.operations} | {reference_robot})
        return Plan(reference_robot, robots, self.operations)

    def _pick_place(self, index: int, path: np.ndarray) -> None:
        if not self.grasps:
            span = self.arms[0].gripper.max_opening_m - 2 * self.settings.grasp_clearance_m
            raise PlanningError(
                f"segment {index} (unconstrained): gripper span: the object's closest faces "
                f"are {min(self.size_m):.3f} m apart, the gripper holds at most {span:.3f} m "
                f"({self.arms[0].gripper.max_opening_m:.3f} m open, "
                f"{self.settings.grasp_clearance_m:.3f} m clearance each side)"
            )
        failures: list[str] = []
        for arm in self._arm_order():
            for grasp in self._grasp_order(path[0]):
                try:
                    self._check_ends(arm, path @ grasp.T_object_from_tool, grasp.width_m)
                    leg = self._carry_leg(arm, grasp, path)
                except WaypointFailure as error:
                    failures.append(f"robot '{arm.name}', grasp '{grasp.name}': {error}")
                    continue
                self._emit_leg(leg, "pick_place", index, f"pick and place, grasp {grasp.name}")
                return
        self._split_carry(index, path, failures)

    def _split_carry(self, index: int, path: np.ndarray, failures: list[str]) -> None:
        """Two legs with a put-down on the table between: a regrasp (same robot) or a
        hand-over (another robot). The put-down is the stable pose nearest the carried one at
        a waypoint both legs reach, set down where the carton then is, or where it started or
        ends."""
        reach = self._reach(path)
        for (arm_a, grasp_a, last_a), (arm_b, grasp_b, first_b) in _pairs(reach):
            if first_b > last_a:
                continue
            for split, spot in self._put_downs(path, first_b, last_a):
                legs = self._split_legs(path, split, spot, (arm_a, grasp_a), (arm_b, grasp_b))
                if isinstance(legs, str):
                    failures.append(legs)
                    continue
                first, second = legs
                self._emit_leg(
                    first, "pick_place", index, f"carry to a put-down, grasp {grasp_a.name}"
                )
                kind = "regrasp" if arm_a is arm_b else "handover"
                self._emit_leg(second, kind, index, f"{kind} from the table, grasp {grasp_b.name}")
                return
        raise PlanningError(
            f"segment {index} (unconstrained): no robot and grasp can carry the object, and no "
            "put-down on the table splits it into two feasible legs; tried:\n  "
            + "\n  ".join(failures[-12:])
        )

    def _put_downs(
        self, path: np.ndarray, first: int, last: int
    ) -> Iterator[tuple[int, np.ndarray]]:
        """Candidate (waypoint, put-down pose) pairs between the waypoints both legs reach."""
        middle, quarter = (first + last) // 2, (last - first) // 4
        for split in dict.fromkeys((middle, first + quarter, last - quarter)):
            flat = resting_on(path[split], self.size_m, self.plane, self.settings.place_lift_m)
            for spot in (path[split], path[0], path[-1]):
                shift = spot[:3, 3] - path[split][:3, 3]
                moved = flat.copy()
                moved[:3, 3] += shift - self.plane[:3] * (self.plane[:3] @ shift)
                yield split, moved

    def _split_legs(
        self,
        path: np.ndarray,
        split: int,
        put_down: np.ndarray,
        first_leg: tuple[Arm, Grasp],
        second_leg: tuple[Arm, Grasp],
    ) -> tuple[Leg, Leg] | str:
        """Both legs through a put-down, solved, or the reason they fail."""
        s = self.settings
        down = interpolate(path[split], put_down, s.step_m, s.step_deg)
        (arm_a, grasp_a), (arm_b, grasp_b) = first_leg, second_leg
        state = self.states[arm_a.name]
        try:
            first = self._carry_leg(arm_a, grasp_a, np.concatenate([path[:split], down]))
            self.states[arm_a.name] = RobotState(first.joints_rad[-1], first.samples.commands_m[-1])
            second = self._carry_leg(
                arm_b, grasp_b, np.concatenate([down[::-1], path[split + 1 :]])
            )
        except WaypointFailure as error:
            return f"split at waypoint {split}: {error}"
        finally:
            self.states[arm_a.name] = state
        return first, second

    def _reach(self, path: np.ndarray) -> list[tuple[Arm, Grasp, int, int]]:
        """For each arm and grasp: the last waypoint reached from the start and the first from
        which the end is reached (-1 and len(path) when none)."""
        reach = []
        kept = thinned(path, self.settings.step_m, self.settings.step_deg)
        for arm in self.arms:
            for grasp in self.grasps:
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

    def _push(self, index: int, path: np.ndarray) -> None:
        """Push along the path in one stroke per contact the motion calls for."""
        up = path[0, :3, :3].T @ self.plane[:3]
        strokes = self._strokes(path, up)
        for number, (first, last, normals) in enumerate(strokes, start=1):
            label = f"push stroke {number} of {len(strokes)}" if len(strokes) > 1 else "push"
            self._push_stroke(index, path[first : last + 1], normals, up, label)

    def _push_stroke(
        self, index: int, path: np.ndarray, normals: list[np.ndarray], up: np.ndarray, label: str
    ) -> None:
        failures = []
        for arm in self._arm_order():
            for lean_deg in (self.settings.push_tilt_deg, self.settings.push_tilt_deg + 15.0):
                contact, pusher, away = self._pusher(normals, up, lean_deg)
                turned = pusher @ np.diag([-1.0, -1.0, 1.0, 1.0])  # the fingers swapped
                for side, fingers in (("", pusher), (", fingers swapped", turned)):
                    try:
                        self._check_ends(arm, path @ fingers, self.settings.push_opening_m)
                        leg = self._push_leg(arm, fingers, away, path)
                    except WaypointFailure as error:
                        failures.append(f"robot '{arm.name}', lean {lean_deg:g} deg{side}: {error}")
                        continue
                    description = f"{label} {contact}, leaning {lean_deg:g} deg{side}"
                    self._emit_leg(leg, "push", index, description)
                    return
        raise PlanningError(
            f"segment {index} (constrained), {label}: no robot can push the object along it; "
            "tried:\n  " + "\n  ".join(failures)
        )

    def _strokes(self, path: np.ndarray, up: np.ndarray) -> list[tuple[int, int, list]]:
        """The path cut where the contact it needs changes: (first, last, face normals) per
        stroke. A step is pushed on a side face when it runs within `face_push_max_deg` of
        the face's inward normal, else on the corner of the two faces most behind it; strokes
        shorter than `min_stroke_m` join the one before."""
        kept = thinned(path, self.settings.step_m, 360.0)
        motion = _motion_directions(path[kept], up)
        sides = [
            sign * np.eye(3)[axis]
            for axis in range(3)
            if abs(up[axis]) < 0.5
            for sign in (1.0, -1.0)
        ]
        strokes: list[tuple[int, int, list]] = []
        for step, direction in enumerate(motion):
            normals = sorted(sides, key=lambda normal: normal @ direction)[:2]
            off_normal = np.degrees(np.arccos(np.clip(-(normals[0] @ direction), -1.0, 1.0)))
            normals = normals[:1] if off_normal <= self.settings.face_push_max_deg else normals
            first, last = int(kept[step]), int(kept[step + 1])
            if strokes and (
                _same_faces(strokes[-1][2], normals)
                or _length(path, strokes[-1]) < self.settings.min_stroke_m
            ):
                strokes[-1] = (strokes[-1][0], last, strokes[-1][2])
            else:
                strokes.append((first, last, normals))
        if len(strokes) > 1 and _length(path, strokes[-1]) < self.settings.min_stroke_m:
            strokes[-2:] = [(strokes[-2][0], strokes[-1][1], strokes[-2][2])]
        return strokes

    def _pusher(
        self, normals: list[np.ndarray], up: np.ndarray, lean_deg: float
    ) -> tuple[str, np.ndarray, np.ndarray]:
        """How to push on a face (one normal) or a corner (two): a description,
        T_object_from_tool, and the direction (object frame) in which the fingers back away.

        On a face the fingertips push flat, square to it. On a corner they cradle it between
        them, square to the corner's bisector: a V contact pushes along any direction between
        its two faces' normals. The gripper leans into the push by `lean_deg`, so that the
        fingertips touch low down, before the wider palm could touch the top edge.
        """
        into = -sum(normals) / np.linalg.norm(sum(normals))
        names = " and ".join(_face_name(n) for n in normals)
        contact = (
            f"on the {names} face" if len(normals) == 1 else f"on the corner of the {names} faces"
        )
        lateral = np.cross(-up, into)
        rotation = (
            np.column_stack([into, lateral, -up])
            @ Rotation.from_euler("y", lean_deg, degrees=True).as_matrix()
        )
        corners = self.arms[0].gripper.points(self.settings.push_opening_m) @ rotation.T
        reach = np.max(corners @ into) + self.settings.push_gap_m
        half = self.size_m / 2
        corner = sum(normal * (half @ np.abs(normal)) for normal in normals)
        # Back off from the corner until each fingertip's inner front edge lies outside the
        # box: on the outer side of one of the two faces.
        back = max(
            min(reach - tip * (lateral @ n) / max(-(into @ n), 1e-6) for n in normals)
            for tip in (0.5 * self.settings.push_opening_m, -0.5 * self.settings.push_opening_m)
        )
        lowest = self.settings.limits.table_margin_m + 0.002
        height = lowest - np.min(corners @ up) - half @ np.abs(up)
        position = corner - into * back + up * height
        return contact, transform_from_rotation_translation(rotation, position), -into

    def _check_ends(self, arm: Arm, tools: np.ndarray, opening_m: float) -> None:
        """Raise WaypointFailure unless the arm reaches the first and last tool poses of a
        contact: a quick test before a whole leg is solved."""
        for phase, index in (("first contact", 0), ("last contact", len(tools) - 1)):
            try:
                arm.solve(tools[index], opening_m, arm.start_rad)
            except WaypointFailure as error:
                error.waypoint, error.phase = index, phase
                raise

    # -- legs -------------------------------------------------------------------------------

    def _carry_leg(self, arm: Arm, grasp: Grasp, path: np.ndarray) -> Leg:
        """Approach, grasp, carry the object along `path`, release, retreat."""
        s = self.settings
        kept = thinned(path, s.step_m, s.step_deg)
        tools = path[kept] @ grasp.T_object_from_tool
        open_m = min(grasp.width_m + 2 * s.grasp_clearance_m, arm.gripper.max_opening_m)
        samples = self._transit_to(arm, offset_along(tools[0], 2, -s.approach_m), open_m, path[0])
        self._straight(samples, "approach", tools[0], open_m, open_m, s.carry_speed_m_s / 2)
        samples.phase = "grasp"
        samples.hold(0.0, grasp.width_m, s.gripper_s)
        samples.phase = "carry"
        timing = durations(tools, s.carry_speed_m_s, s.turn_speed_deg_s)
        samples.add(tools[1:], 0.0, grasp.width_m, timing[1:], path[kept][1:])
        samples.phase = "release"
        samples.hold(open_m, open_m, s.gripper_s)
        retreat = offset_along(tools[-1], 2, -s.approach_m)
        self._straight(samples, "retreat", retreat, open_m, open_m, s.carry_speed_m_s / 2)
        return self._solve(arm, samples)

    def _push_leg(self, arm: Arm, pusher: np.ndarray, away: np.ndarray, path: np.ndarray) -> Leg:
        """Come down behind the object, push it along `path`, back away."""
        s = self.settings
        o = s.push_opening_m
        kept = thinned(path, s.step_m / 2, s.step_deg / 2)
        tools = self._at_push_height(arm, path[kept] @ pusher)
        back = np.eye(4)  # the pusher moved away from the object, in the object frame
        back[:3, 3] = away * s.push_approach_m
        before, after = self._at_push_height(arm, np.stack([path[0], path[-1]]) @ back @ pusher)
        samples = self._transit_to(arm, before, o, path[0])
        self._straight(samples, "approach", tools[0], o, o, s.push_speed_m_s)
        samples.phase = "push"
        timing = durations(tools, s.push_speed_m_s, s.turn_speed_deg_s)
        samples.add(tools[1:], o, o, timing[1:], path[kept][1:])
        samples.phase = "settle"
        samples.hold(o, o, s.push_settle_s)
        self._straight(samples, "retreat", after, o, o, s.push_speed_m_s)
        return self._solve(arm, samples)

    def _at_push_height(self, arm: Arm, tools: np.ndarray) -> np.ndarray:
        """Pusher poses moved along the table normal so that the gripper's lowest point is
        2 mm above the table margin, whatever tilt the estimated object poses have."""
        lowest = np.array(
            [arm.table_clearance_m(tool, self.settings.push_opening_m) for tool in tools]
        )
        moved = tools.copy()
        wanted = self.settings.limits.table_margin_m + 0.002
        moved[:, :3, 3] += np.outer(wanted - lowest, self.plane[:3])
        return moved

    def _straight(
        self,
        samples: Samples,
        phase: str,
        target: np.ndarray,
        command_m: float,
        opening_m: float,
        speed_m_s: float,
    ) -> None:
        """Add a straight-line move from the last sample to `target`."""
        poses = interpolate(samples.last, target, self.settings.step_m, self.settings.step_deg)
        samples.phase = phase
        timing = durations(poses, speed_m_s, self.settings.turn_speed_deg_s)
        samples.add(poses[1:], command_m, opening_m, timing[1:])

    def _transit_to(
        self, arm: Arm, target: np.ndarray, opening_m: float, object_pose: np.ndarray
    ) -> Samples:
        """From the arm's current pose straight up to the safe height, in joint space to above
        `target` (checked against the table on the way), and straight down to it."""
        s = self.settings
        state = self.states[arm.name]
        current = arm.T_ref_from_robot @ tool_pose(arm.robot, state.joints_rad)
        lift = interpolate(current, self._at_safe_height(current), s.step_m, s.step_deg)
        lift_joints = arm.follow(lift, np.full(len(lift), opening_m), state.joints_rad)
        over, swing = self._swing(arm, target, opening_m, lift_joints[-1], object_pose, len(lift))
        swing_poses = np.array([arm.T_ref_from_robot @ tool_pose(arm.robot, q) for q in swing])
        descent = interpolate(over, target, s.step_m, s.step_deg)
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
        samples.add(descent[1:], opening_m, opening_m, timing[1:])
        return samples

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

    def _solve(self, arm: Arm, samples: Samples) -> Leg:
        """Joints for every sample; a failure names the phase of the waypoint that failed."""
        seed = self.states[arm.name].joints_rad
        try:
            joints = arm.follow(
                np.array(samples.poses), np.array(samples.openings_m), seed, samples.hints
            )
        except WaypointFailure as error:
            error.phase = samples.phases[error.waypoint]
            raise
        return Leg(arm, samples, joints)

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
        joints = arm.follow(lift, np.full(len(lift), state.opening_m), state.joints_rad)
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
        self._emit_leg(
            Leg(arm, samples, np.vstack([joints, home])),
            "transit",
            None,
            "return to the start posture",
        )

    # -- bookkeeping ------------------------------------------------------------------------

    def _emit_leg(self, leg: Leg, kind: str, segment: int | None, description: str) -> None:
        """Append the leg as an operation at the current time; the arm's state follows it."""
        if self.active is not None and self.active is not leg.arm and kind != "transit":
            self._park(self.active)
        arm, samples = leg.arm, leg.samples
        times = self.time_s + np.cumsum(samples.durations_s)
        tools = np.array([arm.T_robot_from_ref @ pose for pose in samples.poses])
        objects = np.array([arm.T_robot_from_ref @ pose for pose in samples.objects])
        self.operations.append(
            Operation(
                kind=kind,
                robot=arm.name,
                demo=self.demo,
                segment=segment,
                description=description,
                times_s=times,
                positions_m=tools[:, :3, 3],
                quaternions_xyzw=Rotation.from_matrix(tools[:, :3, :3]).as_quat(),
                joint_positions_rad=np.array([arm.arm_joints(j) for j in leg.joints_rad]),
                gripper_opening_m=np.array(samples.commands_m),
                object_positions_m=objects[:, :3, 3],
                object_quaternions_xyzw=Rotation.from_matrix(objects[:, :3, :3]).as_quat(),
                phases=list(samples.phases),
            )
        )
        self.time_s = float(times[-1])
        self.states[arm.name] = RobotState(leg.joints_rad[-1], samples.commands_m[-1])
        self.object_pose = samples.object_pose
        self.active = arm if kind != "transit" else self.active

    def _arm_order(self) -> list[Arm]:
        """The arm that moved last first (no needless hand-over), then the others in order."""
        return sorted(self.arms, key=lambda arm: arm is not self.active)

    def _grasp_order(self, T_ref_from_object: np.ndarray) -> list[Grasp]:
        """Grasps from above first: by how closely the approach points down the table normal."""
        up = self.plane[:3]
        return sorted(
            self.grasps,
            key=lambda g: (T_ref_from_object[:3, :3] @ g.T_object_from_tool[:3, 2]) @ up,
        )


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


def _pairs(reach: list[tuple[Arm, Grasp, int, int]]) -> Iterator[tuple[tuple, tuple]]:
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
