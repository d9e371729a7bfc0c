"""Robot models: where a URDF named in scene.toml or a recipe is found, and its arm's joints.

A name is looked up relative to the file that names it, then in each of the model folders
(`urdf_folders`: pybullet_data's models, e.g. `franka_panda/panda.urdf`). The scene loader
takes the folders as an argument, so it depends on no simulator package.
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from collections.abc import Sequence
from pathlib import Path

ARM_JOINT_TYPES = ("revolute", "continuous")


def urdf_folders() -> tuple[Path, ...]:
    """The model folders searched after the naming file's own: pybullet_data's."""
    import pybullet_data  # the simulator's data package, only when a name is looked up

    return (Path(pybullet_data.getDataPath()),)


def find_urdf(name: str, first: Path, folders: Sequence[Path]) -> Path | None:
    """The absolute path of the URDF `name` relative to `first` or to one of `folders`."""
    for folder in (first, *folders):
        candidate = Path(folder) / name
        if candidate.is_file():
            return candidate.resolve()
    return None


def arm_joint_count(urdf: Path) -> int | None:
    """How many revolute joints the URDF declares (None when it is not readable XML)."""
    try:
        root = ElementTree.parse(urdf).getroot()
    except (ElementTree.ParseError, OSError):
        return None
    return sum(joint.get("type") in ARM_JOINT_TYPES for joint in root.iter("joint"))
