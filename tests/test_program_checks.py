"""The joint limits `workbench replay` checks a program against: read from the URDF, they are
the limits PyBullet loads, in the order of a program's joints."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data
import pytest

from workbench.errors import DataFileError
from workbench.robotics.joint_limits import urdf_joint_limits
from workbench.robotics.kinematics import load_robot

PANDA = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"


def test_urdf_limits_are_pybullets_for_the_arm_joints() -> None:
    client = p.connect(p.DIRECT)
    try:
        robot = load_robot(client, PANDA)
    finally:
        p.disconnect(client)
    limits = urdf_joint_limits(PANDA)
    arm = robot.chain  # the joints that move the tool: the fingers' are not a program's
    assert limits.names == tuple(np.array(robot.joint_names)[arm])
    np.testing.assert_allclose(limits.lower_rad, robot.lower_rad[arm])
    np.testing.assert_allclose(limits.upper_rad, robot.upper_rad[arm])


def test_a_continuous_joint_has_no_limits_and_a_broken_urdf_is_named(tmp_path: Path) -> None:
    urdf = tmp_path / "wheel.urdf"
    urdf.write_text(
        '<robot name="w"><link name="base"/><link name="wheel"/><link name="arm"/>'
        '<joint name="spin" type="continuous"><parent link="base"/><child link="wheel"/>'
        '</joint><joint name="arm" type="revolute"><parent link="base"/><child link="arm"/>'
        '<limit lower="-1" upper="2"/></joint></robot>'
    )
    limits = urdf_joint_limits(urdf)
    assert limits.names == ("spin", "arm")
    assert list(limits.lower_rad) == [-np.inf, -1.0] and list(limits.upper_rad) == [np.inf, 2.0]
    urdf.write_text("<robot")
    with pytest.raises(DataFileError, match=r"wheel\.urdf: not a readable URDF"):
        urdf_joint_limits(urdf)
