"""The exports of every program (workbench.exports) on every shipped scene: program.json is a
`workbench-program/2` within its joints' velocity limits, a `/1` file still loads, the
trajectory CSV replays as the program does when both run open loop (as a cell runs them), and
the rosbag2 read back by rosbags' reader holds the CSV's trajectories."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from workbench.errors import DataFileError
from workbench.exports import read_rosbag, read_trajectory_csv, trajectory_csv_name
from workbench.exports.ros import topic_of
from workbench.framework.pipeline import replay_program, replay_trajectories
from workbench.framework.plugins import PluginManager
from workbench.framework.stages import no_progress
from workbench.geometry import rotation_angle_deg
from workbench.model import Program, ReplayResult
from workbench.robotics.timing import peak_ratios, robot_motion_limits
from workbench_plugins.replay.executor import PyBulletExecutor

SCENES = ["push_pick_push", "regrasp", "dual", "bundle", "push_pick_push_robot_error"]
OPEN_LOOP = {"feedback": False, "regrasp_feedback": False, "carry_feedback": False}


def _programs(run_root: Path) -> list[Path]:
    return sorted(run_root.glob("*/program.json"))


@pytest.mark.parametrize("name", [*SCENES, "push_pick_push_xarm", "dual_mixed"])
def test_programs_keep_every_joint_within_its_urdf_velocity_limit(replayed, name) -> None:
    scene, run = replayed(name)
    for path in _programs(run.root):
        program = Program.load(path)
        assert json.loads(path.read_text())["schema"] == "workbench-program/2"
        for robot, names in program.joint_names.items():
            limits = robot_motion_limits(scene, robot)
            assert tuple(names) == limits.names
            ops = [op for op in program.plan.operations if op.robot == robot]
            times = np.concatenate([op.times_s for op in ops])
            joints = np.concatenate([op.joint_positions_rad for op in ops])
            velocity, acceleration = peak_ratios(times, joints, limits)
            assert velocity <= 1.0 and acceleration <= 1.0, (path, robot)
            of_robot = [op.robot == robot for op in program.plan.operations]
            velocities = np.concatenate(
                [
                    v
                    for v, mine in zip(program.joint_velocities_rad_s, of_robot, strict=True)
                    if mine
                ]
            )
            assert np.all(np.abs(velocities) <= limits.velocity_rad_s), (path, robot)


def _final_pose(result: Path) -> tuple[np.ndarray, np.ndarray]:
    path = ReplayResult.load(result).path
    return path.positions_m[-1], path.matrices()[-1, :3, :3]


@pytest.mark.parametrize("name", SCENES)
def test_the_csv_replays_as_the_program_does(replayed, name, tmp_path) -> None:
    """Both open loop: the CSV ends within 0.5 mm and 0.5 deg of the program.json; neither
    replay hits a joint limit."""
    _, run = replayed(name)
    manager, executor = PluginManager.discover(), PyBulletExecutor(**OPEN_LOOP)
    for path in _programs(run.root):
        program = Program.load(path)
        files = [path.parent / trajectory_csv_name(robot) for robot in program.joint_names]
        by_csv, by_program = tmp_path / "csv.json", tmp_path / "program.json"
        replay_trajectories(executor, files, by_csv, manager, no_progress)
        replay_program(executor, path, by_program, manager, no_progress)
        (csv_at, csv_turn), (program_at, program_turn) = (
            _final_pose(by_csv),
            _final_pose(by_program),
        )
        assert np.linalg.norm(csv_at - program_at) <= 0.0005, path
        assert rotation_angle_deg(csv_turn, program_turn) <= 0.5, path
        for result in (by_csv, by_program):
            events = ReplayResult.load(result).events
            assert not [event for event in events if event.kind == "joint limit"], (path, events)


@pytest.mark.parametrize("name", [*SCENES, "push_pick_push_xarm", "dual_mixed"])
def test_the_replays_commands_replay_as_the_run_did(replayed, name, tmp_path) -> None:
    """The commands the run's closed-loop replay sent (replay_trajectory_<robot>.csv, one per
    robot that moves), replayed as trajectory CSVs, end within 0.5 mm and 0.5 deg of it."""
    _, run = replayed(name)
    manager, executor = PluginManager.discover(), PyBulletExecutor()
    for path in _programs(run.root):
        robots = Program.load(path).joint_names
        files = [path.parent / f"replay_{trajectory_csv_name(robot)}" for robot in robots]
        assert set(ReplayResult.load(path.parent / "replay.json").commands) == set(robots)
        by_csv = tmp_path / f"{path.parent.name}.json"
        replay_trajectories(executor, files, by_csv, manager, no_progress)
        (csv_at, csv_turn), (run_at, run_turn) = (
            _final_pose(by_csv),
            _final_pose(path.parent / "replay.json"),
        )
        assert np.linalg.norm(csv_at - run_at) <= 0.0005, path
        assert rotation_angle_deg(csv_turn, run_turn) <= 0.5, path


@pytest.mark.parametrize("name", SCENES)
def test_the_rosbag_holds_the_csvs_trajectories(replayed, name) -> None:
    _, run = replayed(name)
    for path in _programs(run.root):
        bag = read_rosbag(path.parent / "rosbag2")
        for robot in Program.load(path).joint_names:
            csv = read_trajectory_csv(path.parent / trajectory_csv_name(robot))
            messages = bag[topic_of(robot)]
            assert all(names == list(csv.joint_names) for _, names, _, _ in messages)
            times = np.concatenate([times for _, _, times, _ in messages])
            positions = np.concatenate([positions for _, _, _, positions in messages])
            bag_rows, csv_rows = (
                _distinct(times, positions),
                _distinct(csv.times_s, csv.positions_rad),
            )
            assert np.allclose(times[bag_rows], csv.times_s[csv_rows], atol=1e-9, rtol=0)
            assert np.array_equal(positions[bag_rows], csv.positions_rad[csv_rows])


def _distinct(times_s: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """The waypoints that differ from the one before in time or in a joint (the bag's
    messages repeat the waypoint where one operation hands on to the next, its time then
    rounded to the nanosecond twice, as one message's end and the next one's stamp: a
    difference of 2 ns or less is no difference)."""
    moved = np.any(np.diff(positions, axis=0) != 0, axis=1) | (np.diff(times_s) > 2e-9)
    return np.concatenate([[True], moved])


def test_the_yaml_holds_one_message_per_operation(replayed) -> None:
    _, run = replayed("dual")
    program = Program.load(run.root / "demo" / "program.json")
    for robot in program.joint_names:
        documents = list(
            yaml.safe_load_all((run.root / "demo" / f"joint_trajectory_{robot}.yaml").read_text())
        )
        ops = [op for op in program.plan.operations if op.robot == robot]
        assert len(documents) == len(ops)
        for document, op in zip(documents, ops, strict=True):
            assert document["joint_names"] == program.joint_names[robot]
            assert np.array_equal(
                [p["positions"] for p in document["points"]], op.joint_positions_rad
            )
            start = document["header"]["stamp"]
            assert start["sec"] + start["nanosec"] / 1e9 == pytest.approx(op.times_s[0], abs=1e-9)


def test_a_version_1_program_still_loads_and_replays(replayed, tmp_path) -> None:
    """A /1 file (no joint names, no velocities) loads with neither and saves as /1 again."""
    _, run = replayed("push_pick_push")
    data = json.loads((run.root / "demo" / "program.json").read_text())
    data["schema"] = "workbench-program/1"
    del data["joint_names"]
    for operation in data["operations"]:
        for waypoint in operation["waypoints"]:
            del waypoint["velocities"]
    old = run.root / "demo" / "old_program.json"
    old.write_text(json.dumps(data))
    program = Program.load(old)
    assert program.joint_names == {} and program.joint_velocities_rad_s is None
    assert program.data() == data | {"scene": program.data()["scene"]}
    assert program.plan.operations[0].times_s.tolist() == [
        w["t"] for w in data["operations"][0]["waypoints"]
    ]
    old.unlink()


def test_a_version_2_program_round_trips(tmp_path) -> None:
    """Joint names and velocities come back as written, bit for bit."""
    program = Program.load(_version_2_file(tmp_path))
    program.save(tmp_path / "again.json")
    assert Program.load(tmp_path / "again.json") == program
    assert program.joint_names == {"left": ["a", "b"]}
    assert program.joint_velocities_rad_s[0].tolist() == [[0.0, 0.0], [0.25, -0.5], [0.0, 0.0]]


def _version_2_file(folder: Path) -> Path:
    waypoints = [
        {
            "t": t,
            "joints": [t / 4, -t / 2],
            "velocities": velocities,
            "gripper": 0.04,
            "phase": "transit",
            "tool": [0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0],
            "object": [0.4, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0],
        }
        for t, velocities in ((0.0, [0.0, 0.0]), (1.0, [0.25, -0.5]), (2.0, [0.0, 0.0]))
    ]
    operation = {"robot": "left", "kind": "transit", "segment": None, "description": "move"}
    data = {
        "schema": "workbench-program/2",
        "scene": str(folder),
        "demo": "demo",
        "reference_robot": "left",
        "robots": ["left"],
        "joint_names": {"left": ["a", "b"]},
        "operations": [operation | {"waypoints": waypoints}],
    }
    path = folder / "program.json"
    path.write_text(json.dumps(data))
    return path


def test_a_version_2_program_without_velocities_is_refused(tmp_path) -> None:
    path = _version_2_file(tmp_path)
    data = json.loads(path.read_text())
    del data["operations"][0]["waypoints"][1]["velocities"]
    path.write_text(json.dumps(data))
    with pytest.raises(DataFileError, match=r"field 'operations\[0\]\.waypoints\[1\]\.velocities'"):
        Program.load(path)
