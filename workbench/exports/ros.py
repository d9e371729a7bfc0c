"""ROS 2 `trajectory_msgs/msg/JointTrajectory` messages of a program: one per robot and
operation, its points' `time_from_start` counted from the operation's first waypoint and its
header stamp the operation's start (program time). Written as YAML (the form `ros2 topic
echo` prints, one document per operation) and in a rosbag2 through the pure-Python `rosbags`
package, one topic per robot (`/<robot>/joint_trajectory`), each message at its stamp."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from workbench.errors import DataFileError
from workbench.io import write_text
from workbench.model import Operation, Program

MESSAGE_TYPE = "trajectory_msgs/msg/JointTrajectory"
BAG_VERSION = 9


def topic_of(robot: str) -> str:
    """The rosbag2 topic of a robot's trajectories."""
    return f"/{robot}/joint_trajectory"


def _nanoseconds(time_s: float) -> int:
    return round(time_s * 1e9)


def _duration(time_s: float) -> dict[str, int]:
    sec, nanosec = divmod(_nanoseconds(time_s), 1_000_000_000)
    return {"sec": sec, "nanosec": nanosec}


def _message_data(program: Program, index: int) -> dict:
    """One operation's message as plain data (the YAML's and the bag's)."""
    op: Operation = program.plan.operations[index]
    start = float(op.times_s[0])
    velocities = program.joint_velocities_rad_s[index]
    return {
        "header": {"stamp": _duration(start), "frame_id": ""},
        "joint_names": list(program.joint_names[op.robot]),
        "points": [
            {
                "positions": op.joint_positions_rad[k].tolist(),
                "velocities": velocities[k].tolist(),
                "accelerations": [],
                "effort": [],
                "time_from_start": _duration(float(op.times_s[k]) - start),
            }
            for k in range(len(op.times_s))
        ],
    }


def write_yaml(program: Program, robot: str, path: Path) -> None:
    """Write a robot's messages as YAML, one document per operation, each headed by a comment
    naming the operation (flow lists are JSON, which YAML reads as is)."""
    documents = []
    for index, op in enumerate(program.plan.operations):
        if op.robot != robot:
            continue
        data = _message_data(program, index)
        stamp = data["header"]["stamp"]
        lines = [
            f"# operation {index}: {op.kind} ({op.robot}) {op.description}".rstrip(),
            "header:",
            "  stamp:",
            f"    sec: {stamp['sec']}",
            f"    nanosec: {stamp['nanosec']}",
            "  frame_id: ''",
            "joint_names:",
            *(f"- {json.dumps(name)}" for name in data["joint_names"]),
            "points:",
        ]
        for point in data["points"]:
            duration = point["time_from_start"]
            lines += [
                f"- positions: {json.dumps(point['positions'])}",
                f"  velocities: {json.dumps(point['velocities'])}",
                "  accelerations: []",
                "  effort: []",
                "  time_from_start:",
                f"    sec: {duration['sec']}",
                f"    nanosec: {duration['nanosec']}",
            ]
        documents.append("\n".join(lines))
    write_text(path, "\n---\n".join(documents) + "\n")


def write_rosbag(program: Program, folder: Path) -> None:
    """Write every robot's messages into the rosbag2 `folder` (replaced whole: written beside
    it first, then renamed into place)."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    staging = folder.with_name(f".{folder.name}.partial")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    bag = staging / folder.name  # the bag names its database after its folder
    with Writer(bag, version=BAG_VERSION) as writer:
        connections = {
            robot: writer.add_connection(topic_of(robot), MESSAGE_TYPE, typestore=store)
            for robot in program.plan.robots
            if any(op.robot == robot for op in program.plan.operations)
        }
        for index, op in enumerate(program.plan.operations):
            message = _message(types, _message_data(program, index))
            stamp = _nanoseconds(float(op.times_s[0]))
            writer.write(connections[op.robot], stamp, store.serialize_cdr(message, MESSAGE_TYPE))
    shutil.rmtree(folder, ignore_errors=True)
    bag.rename(folder)
    staging.rmdir()


def _message(types: dict, data: dict) -> object:
    time = types["builtin_interfaces/msg/Time"]
    duration = types["builtin_interfaces/msg/Duration"]
    point = types["trajectory_msgs/msg/JointTrajectoryPoint"]
    header = types["std_msgs/msg/Header"](stamp=time(**data["header"]["stamp"]), frame_id="")
    points = [
        point(
            positions=np.array(entry["positions"], float),
            velocities=np.array(entry["velocities"], float),
            accelerations=np.zeros(0),
            effort=np.zeros(0),
            time_from_start=duration(**entry["time_from_start"]),
        )
        for entry in data["points"]
    ]
    return types[MESSAGE_TYPE](header=header, joint_names=data["joint_names"], points=points)


def read_rosbag(folder: Path) -> dict[str, list[tuple[float, list[str], np.ndarray, np.ndarray]]]:
    """A rosbag2's joint trajectories by topic, read with `rosbags`' reader: per message, its
    stamp (s), joint names, its points' times (stamp plus `time_from_start`, s) and
    positions [point, joint] (rad). DataFileError when `folder` is not a readable bag."""
    from rosbags.rosbag2 import Reader, ReaderError
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    found: dict[str, list] = {}
    try:
        with Reader(folder) as reader:
            for connection, stamp, raw in reader.messages():
                message = store.deserialize_cdr(raw, connection.msgtype)
                start = stamp / 1e9
                times = [
                    start + p.time_from_start.sec + p.time_from_start.nanosec / 1e9
                    for p in message.points
                ]
                positions = np.array([p.positions for p in message.points], float)
                found.setdefault(connection.topic, []).append(
                    (start, list(message.joint_names), np.array(times), positions)
                )
    except ReaderError as error:
        raise DataFileError(f"{folder}: not a readable rosbag2 ({error})") from None
    return found
