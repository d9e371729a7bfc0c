"""Random demonstration families: seeded recipes nobody tuned the pipeline for.

`random_recipe(seed)` samples one recipe (the same dictionary a recipe TOML file holds), every
choice drawn from the ranges of `FamilyRanges` (docs/simulation.md lists them): the carton's
size and start pose across the reachable table, 1-4 operations (pushes in any direction, on a
face or a corner, turning up to 60 deg; carries lifting, turning up to 180 deg about the
vertical and rolling onto another face), rests of various lengths, the demonstrator's hand
(which hides markers as a real hand does), two cameras placed around the table, one robot or
two facing each other. Every sample is physically plausible: the carton stays on the table,
within reach of a robot (a push's whole stroke within one robot's) and clear of every robot's
base, and carries grasp it across an axis the hand (and a robot's gripper) can span.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from scipy.spatial.transform import Rotation

from workbench.io import write_text
from workbench.simulation.simulate import Progress, simulate_scene

TABLE_CENTER_XY_M = (0.5, 0.0)
TABLE_TOP_Z_M = 0.625
MARKER_COLOURS = {
    "red": [230, 30, 30],
    "green": [30, 200, 50],
    "blue": [30, 70, 235],
    "yellow": [240, 220, 30],
    "lime": [140, 230, 30],
}
HAND_COLOURS = {"wrist": [250, 140, 20], "thumb": [20, 220, 220], "index": [150, 50, 230]}
ONE_ROBOT = ({"name": "left", "base_position": [0.0, 0.0, TABLE_TOP_Z_M], "base_rpy": [0, 0, 0]},)
TWO_ROBOTS = (
    {"name": "left", "base_position": [-0.1, 0.0, TABLE_TOP_Z_M], "base_rpy": [0, 0, 0]},
    {"name": "right", "base_position": [1.1, 0.0, TABLE_TOP_Z_M], "base_rpy": [0, 0, 180]},
)


@dataclass(frozen=True)
class FamilyRanges:
    """The ranges a random demonstration is drawn from (lengths m, angles deg, times s)."""

    footprint_m: tuple[float, float] = (0.04, 0.06)  # the carton's x and y extents
    height_m: tuple[float, float] = (0.05, 0.10)
    mass_kg: tuple[float, float] = (0.15, 0.3)
    reach_m: tuple[float, float] = (0.38, 0.64)  # from a robot's base, in the table plane
    bearing_deg: float = 40.0  # the carton's bearing from a robot's forward axis, at most
    operations: tuple[int, int] = (1, 4)
    push_m: tuple[float, float] = (0.05, 0.15)
    push_turn_deg: float = 60.0
    carry_m: tuple[float, float] = (0.06, 0.25)
    lift_m: tuple[float, float] = (0.06, 0.15)
    carry_turn_deg: float = 180.0
    roll_chance: float = 0.3  # of a carry rolling the carton onto another face
    rest_frames: tuple[int, int] = (10, 30)
    camera_heading_deg: float = 30.0  # of the cameras' middle from the +x axis, at most
    camera_separation_deg: tuple[float, float] = (70.0, 110.0)  # in azimuth
    camera_distance_m: tuple[float, float] = (0.9, 1.3)
    camera_height_m: tuple[float, float] = (1.35, 1.6)
    camera_fov_deg: tuple[float, float] = (34.0, 42.0)
    two_robots_chance: float = 0.25


def random_recipe(seed: int, ranges: FamilyRanges = FamilyRanges()) -> dict[str, Any]:
    """One random demonstration's recipe, the same for the same seed."""
    generator = np.random.default_rng(seed)
    two = generator.random() < ranges.two_robots_chance
    robots = TWO_ROBOTS if two else ONE_ROBOT
    size = [*generator.uniform(*ranges.footprint_m, 2), generator.uniform(*ranges.height_m)]
    start = _reachable_point(generator, ranges, robots[:1])
    yaw = round(float(generator.uniform(-180.0, 180.0)), 2)
    steps = Demonstration(generator, ranges, robots, size, start, yaw).steps()
    return {
        "name": f"random-{seed}",
        "seed": int(seed),
        "video": {"width": 640, "height": 416, "fps": 15.0, "codec": "mp4v", "noise_sigma": 2.0},
        "cameras": _cameras(generator, ranges, two),
        "table": {"center": list(TABLE_CENTER_XY_M)},
        "robots": [_robot(robot) for robot in robots],
        "calibration": {
            "reference_robot": "left",
            "marker": {"color": [255, 0, 255], "radius": 0.01, "offset": [0.0, 0.0, 0.15]},
            "grid_n": 3,
            "rest_frames": 3,
            "move_s": 0.3,
        },
        "object": {
            "size": _rounded(size),
            "mass": round(float(generator.uniform(*ranges.mass_kg)), 3),
            "color": [190, 150, 100],
            "marker_radius": 0.008,
            "start": {"position": _rounded(start), "yaw": yaw},
            "markers": _markers(size, 0.008),
        },
        "hand": {
            "marker_radius": 0.007,
            "markers": [{"name": name, "color": rgb} for name, rgb in HAND_COLOURS.items()],
        },
        "demonstrations": [{"name": "demo", "steps": steps}],
    }


class Demonstration:
    """The steps of one random demonstration, drawn one operation at a time from the carton's
    pose (position on the table and orientation) after the step before."""

    def __init__(
        self,
        generator: np.random.Generator,
        ranges: FamilyRanges,
        robots: tuple[dict, ...],
        size: list[float],
        start_xy: np.ndarray,
        yaw_deg: float,
    ) -> None:
        self.generator, self.ranges, self.robots = generator, ranges, robots
        self.size = np.array(size)
        self.xy = np.array(start_xy, float)
        self.orientation = Rotation.from_euler("z", yaw_deg, degrees=True)

    def steps(self) -> list[dict[str, Any]]:
        count = int(
            self.generator.integers(self.ranges.operations[0], self.ranges.operations[1] + 1)
        )
        steps = [self._rest(lasting=True)]
        for _ in range(count):
            carry = self.generator.random() < 0.5
            step = (self._carry() or self._push()) if carry else (self._push() or self._carry())
            if step is not None:
                steps += [step, self._rest()]
        steps[-1] = self._rest(lasting=True)
        return steps

    def _rest(self, lasting: bool = False) -> dict[str, Any]:
        low, high = self.ranges.rest_frames
        return {
            "kind": "rest",
            "frames": int(self.generator.integers(high if lasting else low, high + 1)),
        }

    def _push(self) -> dict[str, Any] | None:
        """A slide in any direction (the hand pushing a face or a corner from behind)."""
        for _ in range(50):
            distance = self.generator.uniform(*self.ranges.push_m)
            heading = self.generator.uniform(0.0, 2 * math.pi)
            to = self.xy + distance * np.array([math.cos(heading), math.sin(heading)])
            if self._plausible(to, pushed=True):
                turn = round(float(self.generator.uniform(-1, 1) * self.ranges.push_turn_deg), 2)
                self.xy = to
                self.orientation = Rotation.from_euler("z", turn, degrees=True) * self.orientation
                duration = max(1.5, distance / 0.05)
                return {
                    "kind": "slide",
                    "to": _rounded(to),
                    "turn": turn,
                    "duration": round(duration, 2),
                }
        return None

    def _carry(self) -> dict[str, Any] | None:
        """A pick-and-place across a horizontal axis the hand spans, turning about the
        vertical and perhaps rolling the carton onto another face about that axis."""
        axis = self._grasp_axis()
        if axis is None:
            return None
        for _ in range(50):
            distance = self.generator.uniform(*self.ranges.carry_m)
            heading = self.generator.uniform(0.0, 2 * math.pi)
            to = self.xy + distance * np.array([math.cos(heading), math.sin(heading)])
            if self._plausible(to):
                break
        else:
            return None
        turn = self.generator.uniform(-1, 1) * self.ranges.carry_turn_deg
        change = Rotation.from_euler("z", turn, degrees=True)
        if self.generator.random() < self.ranges.roll_chance:
            along = self.orientation.apply(np.eye(3)[axis])
            change = change * Rotation.from_rotvec(
                self.generator.choice([-1, 1]) * math.pi / 2 * along
            )
        rotate = _rounded(change.as_euler("xyz", degrees=True), 6)  # as the recipe says it
        self.xy = to
        self.orientation = Rotation.from_euler("xyz", rotate, degrees=True) * self.orientation
        lift = float(self.generator.uniform(*self.ranges.lift_m))
        return {
            "kind": "carry",
            "to": _rounded(to),
            "lift": round(lift, 3),
            "rotate": rotate,
            "grasp": "xyz"[axis],
            "duration": round(max(2.5, 1.5 + (distance + 2 * lift) / 0.1), 2),
        }

    def _grasp_axis(self) -> int | None:
        """A horizontal object axis no wider than a grasp spans, drawn among those there are."""
        world = self.orientation.as_matrix()
        horizontal = [
            axis
            for axis in range(3)
            if abs(world[2, axis]) < 0.1 and self.size[axis] <= self.ranges.footprint_m[1]
        ]
        return int(self.generator.choice(horizontal)) if horizontal else None

    def _plausible(self, xy: np.ndarray, pushed: bool = False) -> bool:
        """On the table, within a robot's reach, clear of every robot's base; a push's end
        within the reach of a robot that reaches its start too (a carry may be handed over
        between robots, a push cannot)."""
        return _on_table(xy) and any(
            _in_reach(xy, robot, self.ranges)
            and (not pushed or _in_reach(self.xy, robot, self.ranges))
            for robot in self.robots
        )


def _reachable_point(
    generator: np.random.Generator, ranges: FamilyRanges, robots: tuple[dict, ...]
) -> np.ndarray:
    """A point of the table in reach of the first of `robots`."""
    base = np.array(robots[0]["base_position"][:2])
    forward = math.radians(robots[0]["base_rpy"][2])
    while True:
        distance = generator.uniform(*ranges.reach_m)
        bearing = forward + math.radians(generator.uniform(-1, 1) * ranges.bearing_deg)
        point = base + distance * np.array([math.cos(bearing), math.sin(bearing)])
        if _on_table(point):
            return point


def _in_reach(xy: np.ndarray, robot: dict, ranges: FamilyRanges) -> bool:
    offset = xy - np.array(robot["base_position"][:2])
    forward = math.radians(robot["base_rpy"][2])
    bearing = math.degrees(math.atan2(offset[1], offset[0]) - forward)
    bearing = (bearing + 180.0) % 360.0 - 180.0
    low, high = ranges.reach_m
    return low <= float(np.linalg.norm(offset)) <= high and abs(bearing) <= ranges.bearing_deg


def _on_table(xy: np.ndarray, margin_m: float = 0.15) -> bool:
    """Well inside the stock 1.5 m x 1.0 m table."""
    offset = np.abs(xy - np.array(TABLE_CENTER_XY_M))
    return bool(offset[0] <= 0.75 - margin_m and offset[1] <= 0.5 - margin_m)


def _cameras(
    generator: np.random.Generator, ranges: FamilyRanges, two_robots: bool
) -> list[dict[str, Any]]:
    """Two cameras apart in azimuth, aimed at the work area (azimuths from the table's +x
    axis, seen from the work area): facing the robot across the table, or, with a robot at
    each end, from one of the table's free sides (behind a robot, it hides the work area)."""
    target = [TABLE_CENTER_XY_M[0], TABLE_CENTER_XY_M[1], TABLE_TOP_Z_M + 0.15]
    middle = generator.uniform(-1, 1) * ranges.camera_heading_deg
    if two_robots:
        middle += generator.choice([-90.0, 90.0])
    half = generator.uniform(*ranges.camera_separation_deg) / 2
    cameras = []
    for index, side in enumerate((-1, 1)):
        azimuth = math.radians(middle + side * half)
        distance = generator.uniform(*ranges.camera_distance_m)
        eye = [
            target[0] + distance * math.cos(azimuth),
            target[1] + distance * math.sin(azimuth),
            generator.uniform(*ranges.camera_height_m),
        ]
        fov = round(float(generator.uniform(*ranges.camera_fov_deg)), 2)
        cameras.append(
            {"name": f"cam{index}", "eye": _rounded(eye), "target": target, "fov_deg": fov}
        )
    return cameras


def _robot(placement: dict[str, Any]) -> dict[str, Any]:
    return {
        **placement,
        "urdf": "franka_panda/panda.urdf",
        "grid_center": [0.5, 0.0, 0.2],
        "grid_extent": [0.3, 0.35, 0.2],
    }


def _markers(size: list[float], radius: float) -> list[dict[str, Any]]:
    """Five marker spheres resting on the carton (centres one radius outside a face, or on an
    edge): the shipped cartons' four (one on the top face, three on edges) and one on the
    vertical edge opposite theirs, so that some three are seen by both cameras whichever way
    the carton is turned."""
    hx, hy, hz = (extent / 2 for extent in size)
    edge = radius / math.sqrt(2)
    places = {
        "red": [-0.48 * hx, 0.53 * hy, hz + radius],
        "green": [hx + edge, 0.0, hz + edge],
        "blue": [hx + edge, -(hy + edge), -0.12 * hz],
        "yellow": [0.48 * hx, -(hy + edge), hz + edge],
        "lime": [-(hx + edge), hy + edge, 0.12 * hz],
    }
    return [
        {"name": name, "color": MARKER_COLOURS[name], "position": _rounded(place, 5)}
        for name, place in places.items()
    ]


def _rounded(values: Any, digits: int = 4) -> list[float]:
    return [round(float(value), digits) for value in values]


RenderAll = Callable[[Callable[..., Any], list[tuple[Any, ...]]], None]
"""Calls a function once per tuple of arguments, e.g. side by side on Dask."""


def render_family(
    out: Path,
    count: int,
    seed: int,
    progress: Progress | None = None,
    overrides: Mapping[str, Any] | None = None,
    render: RenderAll | None = None,
) -> list[Path]:
    """Render `count` random demonstrations, seeds `seed`, `seed + 1`, ..., into
    `out/random-<seed>/`, their recipes in `out/recipes/`; returns the scene folders. A scene
    already rendered from the same recipe (and overrides) is kept, so a family grows or
    resumes without rendering anything twice. The scenes to render are rendered one after
    another here, or by `render` (given `simulate_scene` and each scene's arguments)."""
    scenes, pending = [], []
    for scene_seed in range(seed, seed + count):
        recipe = random_recipe(scene_seed)
        text = tomli_w.dumps(recipe) + _overrides_note(overrides)
        path = out / "recipes" / f"{recipe['name']}.toml"
        scene = out / recipe["name"]
        if not (
            path.is_file()
            and path.read_text(encoding="utf-8") == text
            and (scene / "scene.toml").is_file()
        ):
            path.parent.mkdir(parents=True, exist_ok=True)
            write_text(path, text)
            pending.append((path, scene))
        scenes.append(scene)
    if render is not None:
        render(simulate_scene, [(path, scene, None, overrides) for path, scene in pending])
        return scenes
    for index, (path, scene) in enumerate(pending):
        simulate_scene(path, scene, progress, overrides)
        if progress is not None:
            progress("random demonstrations", index + 1, len(pending))
    return scenes


def _overrides_note(overrides: Mapping[str, Any] | None) -> str:
    """A comment recording the overrides a family was rendered with (part of its identity)."""
    if not overrides:
        return ""
    return "".join(
        f"# rendered with {key} = {value!r}\n" for key, value in sorted(overrides.items())
    )
