"""The hand-off from a feedback loop back to the plan (plugins/replay/handoff.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet_data
import pytest
from scipy.spatial.transform import Rotation

from workbench.geometry import rotation_angle_deg, transform_from_rotation_translation
from workbench.model import Operation, Plan
from workbench.simulation.cell import Kinematics
from workbench_plugins.replay.handoff import Handoff, handoff_window

PANDA = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
POSTURE = np.array([0.2, 0.4, -0.1, -2.0, 0.1, 2.4, 0.8])  # fingers down over the table


@pytest.fixture(scope="module")
def kinematics() -> Kinematics:
    return Kinematics(str(PANDA))


def _offset_from(kinematics: Kinematics, joints: np.ndarray) -> np.ndarray:
    """The hand's pose at `joints` relative to its planned pose at POSTURE."""
    return np.linalg.inv(kinematics.T_robot_from_hand(POSTURE)) @ kinematics.T_robot_from_hand(
        joints
    )


def test_the_loops_offset_is_held_then_drawn_to_none(kinematics: Kinematics) -> None:
    """The loop left the hand 12 mm and 4 deg off its planned pose: the retreat keeps that
    offset, and the lift after it takes it back to the plan by its end."""
    turn = Rotation.from_euler("z", 4.0, degrees=True).as_matrix()
    offset = transform_from_rotation_translation(turn, [0.012, -0.004, 0.0])
    T_left = kinematics.T_robot_from_hand(POSTURE) @ offset
    commanded = kinematics.angles_for_hand(T_left, POSTURE)
    handoff = Handoff.after(kinematics, commanded, POSTURE, (2.0, 3.0))
    for time_s, share in ((1.5, 1.0), (2.0, 1.0), (2.5, 0.5), (3.0, 0.0)):
        got = _offset_from(kinematics, handoff.command(time_s, POSTURE, commanded))
        assert np.linalg.norm(got[:3, 3] - share * offset[:3, 3]) < 2e-4, (time_s, got)
        turned = rotation_angle_deg(np.eye(3), got[:3, :3])
        assert abs(turned - share * 4.0) < 0.05, (time_s, turned)
    assert handoff.active(2.9) and not handoff.active(3.0)
    last = Handoff.after(kinematics, commanded, POSTURE, (2.0, np.inf))  # the robot's last op
    held = _offset_from(kinematics, last.command(50.0, POSTURE, commanded))
    assert np.linalg.norm(held[:3, 3] - offset[:3, 3]) < 2e-4


def _operation(kind: str, times_s: list[float], phases: list[str]) -> Operation:
    count = len(times_s)
    return Operation(
        kind, "left", "demo", None, kind, np.array(times_s), np.zeros((count, 3)),
        np.tile([0, 0, 0, 1.0], (count, 1)), np.zeros((count, 7)), np.zeros(count),
        np.zeros((count, 3)), np.tile([0, 0, 0, 1.0], (count, 1)), phases,
    )  # fmt: skip


def test_the_offset_fades_over_the_next_operations_first_phase() -> None:
    push = _operation("push", [0.0, 1.0, 2.0, 3.0], ["push", "push", "settle", "retreat"])
    lift = ["transit lift", "transit lift", "transit swing", "transit descent"]
    transit = _operation("transit", [3.0, 3.5, 4.0, 5.0], lift)
    other = Operation(**{**vars(push), "robot": "right"})
    plan = Plan("left", ["left", "right"], [push, other, transit])
    assert handoff_window(push, plan) == (3.0, 3.5)
    assert handoff_window(transit, plan) == (5.0, np.inf)  # the robot's last: held to the end
