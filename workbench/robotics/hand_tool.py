"""The robot's tool poses that stand for the demonstrator's hand."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.model import PosePath
from workbench.robotics.hand import GripperPath

SWAP_FINGERS = Rotation.from_euler("z", 180.0, degrees=True)
"""Half a turn about the approach axis: a parallel gripper's same grasp, its fingers swapped."""


def tool_poses(gripper: GripperPath, fps: float) -> PosePath:
    """The gripper-equivalent as a pose path: tool point, axes x = closing x approach,
    y = closing, z = approach (the robot gripper's tool frame); invalid frames NaN."""
    valid = gripper.valid & np.all(np.isfinite(gripper.approach), axis=1)
    closing = gripper.closing.copy()
    approach = gripper.approach - np.sum(gripper.approach * closing, axis=1)[:, None] * closing
    quaternions = np.full((len(valid), 4), np.nan)
    if valid.any():
        z = approach[valid] / np.linalg.norm(approach[valid], axis=1)[:, None]
        y = closing[valid]
        matrices = np.stack([np.cross(y, z), y, z], axis=-1)
        quaternions[valid] = Rotation.from_matrix(matrices).as_quat()
    positions = np.where(valid[:, None], gripper.tool_m, np.nan)
    return PosePath(gripper.frames, gripper.frames / fps, positions, quaternions, valid)


def fingers_swapped(tools: PosePath) -> PosePath:
    """The same tool path with the fingers swapped (turned half a turn about the approach)."""
    quaternions = tools.quaternions_xyzw.copy()
    valid = tools.valid
    quaternions[valid] = (Rotation.from_quat(quaternions[valid]) * SWAP_FINGERS).as_quat()
    return dataclasses.replace(tools, quaternions_xyzw=quaternions)
