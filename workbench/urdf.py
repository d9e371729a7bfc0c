"""Robot models: where a URDF named in scene.toml or a recipe is found, what it declares, and
how far its arm reaches.

A name is looked up relative to the file that names it, then in each of the model folders
(`urdf_folders`: pybullet_data's models, e.g. `franka_panda/panda.urdf`); a name that leaves
its folder (an absolute path, `..` out of it) is not looked up. The scene loader takes the
folders as an argument, so it depends on no simulator package.
"""

from __future__ import annotations

import functools
import math
import os
import xml.etree.ElementTree as ElementTree
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

ARM_JOINT_TYPES = ("revolute", "continuous")
MOVABLE_JOINT_TYPES = (*ARM_JOINT_TYPES, "prismatic")
UNBOUNDED_JOINT_TYPES = ("floating", "planar")


class UrdfError(ValueError):
    """A file is not a readable URDF; the message says what was found instead."""


@dataclass(frozen=True)
class UrdfJoint:
    """A joint: its type, the links it joins, its origin in the parent link (m) and its
    `<limit>`'s lower and upper values (None without one; NaN where one is not a number)."""

    name: str
    type: str
    parent: str
    child: str
    origin_m: tuple[float, float, float]
    limit: tuple[float, float] | None = None

    @property
    def travel_m(self) -> float:
        """The farthest a prismatic joint moves (0 for the others and without a limit;
        infinite with a limit that is not a number)."""
        if self.type != "prismatic" or self.limit is None:
            return 0.0
        travel = max(abs(self.limit[0]), abs(self.limit[1]))
        return math.inf if math.isnan(travel) else travel


@dataclass(frozen=True)
class UrdfModel:
    """What the scene checks of a robot model: its links and joints."""

    path: Path
    links: tuple[str, ...]
    joints: tuple[UrdfJoint, ...]

    def arm_joints(self, fingers: Sequence[str]) -> tuple[str, ...]:
        """The names of the movable joints (revolute, continuous, prismatic) other than the
        `fingers`, in the file's order."""
        return tuple(
            joint.name
            for joint in self.joints
            if joint.type in MOVABLE_JOINT_TYPES and joint.name not in fingers
        )

    def reach_m(self, link: str | None = None) -> float:
        """An upper bound (m) of how far `link` (None: any link) gets from the base link's
        origin: the lengths of the joint origins on its way from the base, plus prismatic
        travel; infinite with a floating or planar joint."""
        if any(joint.type in UNBOUNDED_JOINT_TYPES for joint in self.joints):
            return math.inf
        links = self.links if link is None else (link,)
        return max(self._chain_length_m(name) for name in links)

    def _chain_length_m(self, link: str) -> float:
        into = {joint.child: joint for joint in self.joints}
        length, seen = 0.0, set()
        while link in into and link not in seen:
            seen.add(link)
            joint = into[link]
            length += math.dist(joint.origin_m, (0.0, 0.0, 0.0)) + joint.travel_m
            link = joint.parent
        return length


def urdf_folders() -> tuple[Path, ...]:
    """The model folders searched after the naming file's own: pybullet_data's."""
    import pybullet_data  # the simulator's data package, only when a name is looked up

    return (Path(pybullet_data.getDataPath()),)


def stays_inside(name: str) -> bool:
    """True when the relative path `name` leads to a file inside the folder it is looked up in
    (not absolute, no `..` out of it)."""
    return not Path(name).is_absolute() and not os.path.normpath(name).startswith("..")


def find_urdf(name: str, first: Path, folders: Sequence[Path]) -> Path | None:
    """The absolute path of the URDF `name` inside `first` or one of `folders` (None when it
    is in none of them, or leaves the folder it is looked up in)."""
    if not stays_inside(name):
        return None
    for folder in (first, *folders):
        candidate = Path(os.path.normpath(Path(folder) / name))  # as `stays_inside` reads it
        if candidate.is_file():
            return candidate.resolve()
    return None


def read_urdf(path: Path) -> UrdfModel:
    """The links and joints of the URDF at `path`; raises UrdfError when it is not readable
    XML, its root is not `<robot>`, it has no `<link>` or a joint is malformed."""
    try:
        stamp = path.stat()
    except OSError as error:
        raise UrdfError(f"cannot be read ({error.strerror})") from None
    return _parsed(Path(path), stamp.st_mtime_ns, stamp.st_size)


@functools.lru_cache(maxsize=16)
def _parsed(path: Path, mtime_ns: int, size: int) -> UrdfModel:
    """`read_urdf` of one version of a file (its modification time and size)."""
    try:
        root = ElementTree.parse(path).getroot()
    except ElementTree.ParseError as error:
        raise UrdfError(f"is not XML ({error})") from None
    except OSError as error:
        raise UrdfError(f"cannot be read ({error.strerror or error})") from None
    if root.tag != "robot":
        raise UrdfError(f"is XML whose root element is <{root.tag}>, not <robot>")
    links = tuple(link.get("name", "") for link in root.findall("link"))
    if not links:
        raise UrdfError("is a <robot> without any <link>")
    return UrdfModel(path, links, tuple(_joint(element) for element in root.findall("joint")))


def _joint(element: ElementTree.Element) -> UrdfJoint:
    name = element.get("name", "?")
    parent, child = element.find("parent"), element.find("child")
    if parent is None or child is None or not parent.get("link") or not child.get("link"):
        raise UrdfError(f"has a joint '{name}' without a <parent link> and a <child link>")
    origin = element.find("origin")
    text = "0 0 0" if origin is None else origin.get("xyz", "0 0 0")
    try:
        xyz = tuple(float(value) for value in text.split())
    except ValueError:
        xyz = ()
    if len(xyz) != 3 or not all(map(math.isfinite, xyz)):
        raise UrdfError(f"has a joint '{name}' whose origin xyz '{text}' is not 3 numbers")
    kind = element.get("type", "")
    limit = _limit(element)
    return UrdfJoint(name, kind, parent.get("link"), child.get("link"), xyz, limit)


def _limit(element: ElementTree.Element) -> tuple[float, float] | None:
    limit = element.find("limit")
    if limit is None:
        return None
    return _number(limit.get("lower", "0")), _number(limit.get("upper", "0"))


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan
