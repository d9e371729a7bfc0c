"""The simulation recipe: a plain TOML file describing a synthetic scene (docs/simulation.md)."""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import WorkbenchError
from workbench.scene import specs
from workbench.scene.fields import TomlFields, is_number, join
from workbench.scene.sections import read_gripper
from workbench.urdf import find_urdf, urdf_folders

STOCK_TABLE_HEIGHT_M = 0.625
STOCK_TABLE_SIZE_M = (1.5, 1.0)
GRIPPER_MAX_OPENING_M = 0.08
CODECS = ("mp4v", "h264", "MJPG", "png")
STEP_KINDS = ("rest", "slide", "carry")
HAND_MARKER_PLACES = ("wrist", "thumb", "index")
FINGER_RADIUS_M = 0.009  # the simulated hand's fingers (capsules)
PALM_CENTRE_M = np.array([-0.07, 0.0, 0.06])  # the simulated hand's palm (a box), hand frame
PALM_HALF_M = np.array([0.045, 0.035, 0.012])


class RecipeError(WorkbenchError, ValueError):
    """A recipe file is missing, malformed or inconsistent: names the file, field, expectation."""

    def __init__(self, file: Path | str, field: str, expected: str) -> None:
        self.file = Path(file)
        self.field = field
        self.expected = expected
        super().__init__(f"{self.file}: field '{field}': expected {expected}")


@dataclass(frozen=True)
class VideoSpec:
    """Image size (px), frame rate (1/s), codec, MJPG quality (0-100), noise (grey levels)."""

    width_px: int
    height_px: int
    fps: float
    codec: str
    quality: int
    noise_sigma: float
    bitrate_kbps: float = 0.0
    timestamps: bool = False


NO_DISTORTION = (0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SensorSpec:
    """A camera's timing and image effects (docs/simulation.md): start offset and exposure
    (frames), Gaussian noise (grey levels; None: the video's), white-balance gains (r, g, b),
    brightness gradient across the image (u, v: relative gain at the right and bottom edges),
    brightness flicker (relative amplitude, period s)."""

    start_offset_frames: float = 0.0
    exposure_frames: float = 0.0
    noise_sigma: float | None = None
    white_balance: specs.Vector3 = (1.0, 1.0, 1.0)
    light_gradient: tuple[float, float] = (0.0, 0.0)
    light_flicker: tuple[float, float] = (0.0, 1.0)


IDEAL_SENSOR = SensorSpec()


@dataclass(frozen=True)
class CameraSpec:
    """A camera: eye, target, up (world frame, m), vertical field of view (deg) of its
    pinhole part, Brown-Conrady distortion (k1, k2, p1, p2, k3) and sensor effects."""

    name: str
    eye_m: specs.Vector3
    target_m: specs.Vector3
    up: specs.Vector3
    fov_deg: float
    distortion: tuple[float, ...] = NO_DISTORTION
    sensor: SensorSpec = IDEAL_SENSOR


@dataclass(frozen=True)
class LightingSpec:
    """Directional light towards `direction` (world) with Phong coefficients."""

    direction: specs.Vector3
    ambient: float
    diffuse: float
    specular: float
    shadow: bool


@dataclass(frozen=True)
class GridSpec:
    """A robot's calibration grid: centre and extents in its base frame (m)."""

    center_m: specs.Vector3
    extent_m: specs.Vector3


@dataclass(frozen=True)
class ObjectStart:
    """Where the carton starts, resting on its z face: table x, y (m) and yaw (deg)."""

    xy_m: tuple[float, float]
    yaw_deg: float


@dataclass(frozen=True)
class CalibrationSpec:
    """Calibration recording: reference robot, hand marker, n x n x n grid of each robot, rests
    and moves."""

    reference_robot: str
    marker: specs.RobotMarkerSpec
    grid_n: int
    rest_frames: int
    move_s: float
    grids: dict[str, GridSpec]


@dataclass(frozen=True)
class Step:
    """One step of a demonstration path (world frame; lengths m, angles deg, times s)."""

    kind: str
    frames: int = 0
    duration_s: float = 0.0
    to_xy_m: tuple[float, float] = (0.0, 0.0)
    turn_deg: float = 0.0
    rotate_deg: specs.Vector3 = (0.0, 0.0, 0.0)
    lift_m: float = 0.1
    via_m: tuple[specs.Vector3, ...] = ()
    grasp_axis: int = 1
    grasp_offset_m: float = 0.0
    grasp_height_m: float = 0.0


@dataclass(frozen=True)
class DemoSpec:
    """A named demonstration: its path steps, in order."""

    name: str
    steps: tuple[Step, ...]


@dataclass(frozen=True)
class Recipe:
    """A whole synthetic scene."""

    path: Path
    name: str
    seed: int
    video: VideoSpec
    lighting: LightingSpec
    cameras: tuple[CameraSpec, ...]
    cell: specs.CellSpec
    robots: tuple[specs.RobotSpec, ...]
    object: specs.ObjectSpec
    object_start: ObjectStart
    hand: specs.HandSpec | None
    calibration: CalibrationSpec
    demonstrations: tuple[DemoSpec, ...]


def load_recipe(path: Path, overrides: Mapping[str, Any] | None = None) -> Recipe:
    """Read and validate a recipe; `overrides` maps dotted fields (e.g. "video.width") to values."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RecipeError(path, "(file)", "an existing recipe file") from None
    except tomllib.TOMLDecodeError as error:
        raise RecipeError(path, "(syntax)", f"valid TOML ({error})") from None
    for dotted, value in (overrides or {}).items():
        data = _with_override(data, dotted, value, path)
    return parse_recipe(data, path)


def _with_override(data: dict[str, Any], dotted: str, value: Any, path: Path) -> dict[str, Any]:
    """A copy of `data` with the field at `dotted` (list items by index) set to `value`."""
    data = copy.deepcopy(data)
    keys = dotted.split(".")
    node: Any = data
    for key in keys[:-1]:
        try:
            node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
        except (IndexError, ValueError, AttributeError):
            raise RecipeError(path, dotted, "an override naming an existing field") from None
    if isinstance(node, list):
        node[int(keys[-1])] = value
    else:
        node[keys[-1]] = value
    return data


def parse_recipe(data: Mapping[str, Any], path: Path) -> Recipe:
    """Validate parsed TOML `data` (read from `path`, named in errors) into a Recipe."""
    read = TomlFields(path, RecipeError)
    robots = [
        _robot(read, t, f"robots[{i}]", path.parent)
        for i, t in enumerate(read.tables(data, "robots", ""))
    ]
    cameras = tuple(
        _camera(read, t, f"cameras[{i}]") for i, t in enumerate(read.tables(data, "cameras", ""))
    )
    _check_unique(read, [c.name for c in cameras], "cameras", at_least=2)
    _check_unique(read, [spec.name for spec, _, _ in robots], "robots", at_least=1)
    calibration = _calibration(
        read, read.table(data, "calibration", ""), {spec.name: grid for spec, _, grid in robots}
    )
    obj, start = _object(read, read.table(data, "object", ""))
    hand_table = read.table(data, "hand", "", None)
    hand = _hand(read, hand_table) if hand_table is not None else None
    hand_markers = hand.markers if hand else ()
    marker_names = [m.name for m in (*obj.markers, *hand_markers)]
    _check_unique(read, marker_names, "object.markers and hand.markers", at_least=0)
    demos = tuple(
        _demo(read, t, f"demonstrations[{i}]", obj)
        for i, t in enumerate(read.tables(data, "demonstrations", ""))
    )
    _check_unique(read, [d.name for d in demos], "demonstrations", at_least=1)
    table = read.table(data, "table", "", {})
    _check_stock_table(read, table)
    recipe = Recipe(
        path=path,
        name=read.string(data, "name", ""),
        seed=read.integer(data, "seed", "", 0),
        video=_video(read, read.table(data, "video", "", {})),
        lighting=_lighting(read, read.table(data, "lighting", "", {})),
        cameras=cameras,
        cell=specs.CellSpec(
            STOCK_TABLE_HEIGHT_M,
            STOCK_TABLE_SIZE_M,
            {spec.name: placement for spec, placement, _ in robots},
            read.vector(table, "center", "table", 2, specs.TABLE_CENTER_XY_M),
        ),
        robots=tuple(spec for spec, _, _ in robots),
        object=obj,
        object_start=start,
        hand=hand,
        calibration=calibration,
        demonstrations=demos,
    )
    read.refuse_unknown(data)
    return recipe


def _check_unique(read: TomlFields, names: list[str], field: str, at_least: int) -> None:
    if len(set(names)) != len(names) or len(names) < at_least:
        raise read.fail(field, f"at least {at_least} entries with unique names", names)


def _check_stock_table(read: TomlFields, table: Mapping[str, Any]) -> None:
    height = read.number(table, "height", "table", STOCK_TABLE_HEIGHT_M)
    size = read.vector(table, "size", "table", 2, list(STOCK_TABLE_SIZE_M))
    if abs(height - STOCK_TABLE_HEIGHT_M) > 1e-9:
        raise read.fail("table.height", f"{STOCK_TABLE_HEIGHT_M} (pybullet_data table)", height)
    if max(abs(a - b) for a, b in zip(size, STOCK_TABLE_SIZE_M, strict=True)) > 1e-9:
        raise read.fail("table.size", f"{list(STOCK_TABLE_SIZE_M)} (pybullet_data table)", size)


def _video(read: TomlFields, t: Mapping[str, Any]) -> VideoSpec:
    return VideoSpec(
        width_px=read.integer(t, "width", "video", 640, low=16),
        height_px=read.integer(t, "height", "video", 416, low=16),
        fps=read.number(t, "fps", "video", 15.0, low=1.0, high=240.0),
        codec=read.string(t, "codec", "video", "mp4v", CODECS),
        quality=read.integer(t, "quality", "video", 90, low=1),
        noise_sigma=read.number(t, "noise_sigma", "video", 2.0, low=0.0, high=50.0),
        bitrate_kbps=read.number(t, "bitrate_kbps", "video", 0.0, low=0.0, high=1e5),
        timestamps=read.value(
            t, "timestamps", "video", "true or false", lambda v: isinstance(v, bool), False
        ),
    )


def _lighting(read: TomlFields, t: Mapping[str, Any]) -> LightingSpec:
    shadow = read.value(
        t, "shadow", "lighting", "true or false", lambda v: isinstance(v, bool), True
    )
    return LightingSpec(
        direction=read.vector(t, "direction", "lighting", 3, [0.4, -0.3, 1.0]),
        ambient=read.number(t, "ambient", "lighting", 0.6, 0.0, 1.0),
        diffuse=read.number(t, "diffuse", "lighting", 0.45, 0.0, 1.0),
        specular=read.number(t, "specular", "lighting", 0.1, 0.0, 1.0),
        shadow=shadow,
    )


def _camera(read: TomlFields, t: Mapping[str, Any], where: str) -> CameraSpec:
    return CameraSpec(
        name=read.string(t, "name", where),
        eye_m=read.vector(t, "eye", where, 3),
        target_m=read.vector(t, "target", where, 3),
        up=read.vector(t, "up", where, 3, [0.0, 0.0, 1.0]),
        fov_deg=read.number(t, "fov_deg", where, 45.0, low=5.0, high=120.0),
        distortion=read.vector(t, "distortion", where, 5, list(NO_DISTORTION)),
        sensor=_sensor(read, t, where),
    )


def _sensor(read: TomlFields, t: Mapping[str, Any], where: str) -> SensorSpec:
    """A camera's sensor effects; every field defaults to none (an ideal, synchronised camera)."""
    default = IDEAL_SENSOR
    in_range = "a number in [0, 50]"
    noise = read.value(
        t, "noise_sigma", where, in_range, lambda v: is_number(v) and 0 <= v <= 50, None
    )
    flicker = read.vector(t, "light_flicker", where, 2, list(default.light_flicker))
    if not 0 <= flicker[0] < 1 or flicker[1] <= 0:
        raise read.fail(join(where, "light_flicker"), "[amplitude in 0..1, period > 0 s]", flicker)
    gradient = read.vector(t, "light_gradient", where, 2, list(default.light_gradient))
    if max(abs(g) for g in gradient) >= 1:
        raise read.fail(join(where, "light_gradient"), "two gains within -1..1", gradient)
    balance = read.vector(t, "white_balance", where, 3, list(default.white_balance))
    if min(balance) <= 0 or max(balance) > 4:
        raise read.fail(join(where, "white_balance"), "three gains in (0, 4]", balance)
    return SensorSpec(
        start_offset_frames=read.number(t, "start_offset_frames", where, 0.0, -1000.0, 1000.0),
        exposure_frames=read.number(t, "exposure_frames", where, 0.0, low=0.0, high=1.0),
        noise_sigma=None if noise is None else float(noise),
        white_balance=balance,
        light_gradient=gradient,
        light_flicker=flicker,
    )


def _robot(
    read: TomlFields, t: Mapping[str, Any], where: str, folder: Path
) -> tuple[specs.RobotSpec, specs.RobotPlacement, GridSpec]:
    name = read.string(t, "name", where)
    given = read.string(t, "urdf", where, "franka_panda/panda.urdf")
    urdf = find_urdf(given, folder, urdf_folders())
    if urdf is None:
        expected = "a URDF path relative to the recipe or inside pybullet_data"
        raise read.fail(join(where, "urdf"), expected, given)
    gripper = read_gripper(read, t, where, urdf, given)
    joints = len(gripper.home_deg)
    placement = specs.RobotPlacement(
        base_position_m=read.vector(t, "base_position", where, 3),
        base_rpy_deg=read.vector(t, "base_rpy", where, 3, [0.0, 0.0, 0.0]),
        joint_offsets_deg=read.vector(t, "joint_offsets", where, joints, [0.0] * joints),
        home_deg=read.vector(t, "home", where, joints, list(gripper.home_deg)),
    )
    grid = GridSpec(
        center_m=read.vector(t, "grid_center", where, 3, [0.5, 0.0, 0.2]),
        extent_m=read.vector(t, "grid_extent", where, 3, [0.3, 0.3, 0.2]),
    )
    return specs.RobotSpec(name, urdf, given, gripper), placement, grid


def _calibration(
    read: TomlFields, t: Mapping[str, Any], grids: dict[str, GridSpec]
) -> CalibrationSpec:
    reference = read.string(t, "reference_robot", "calibration", next(iter(grids)))
    if reference not in grids:
        raise read.fail("calibration.reference_robot", f"one of {list(grids)}", reference)
    marker = read.table(t, "marker", "calibration", {})
    default = specs.RobotMarkerSpec("calibration", (255, 0, 255), (0.0, 0.0, 0.15))
    return CalibrationSpec(
        reference_robot=reference,
        marker=specs.RobotMarkerSpec(
            "calibration",
            read.color(marker, "color", "calibration.marker", list(default.color_rgb)),
            read.vector(marker, "offset", "calibration.marker", 3, list(default.position_m)),
            radius_m=read.number(
                marker, "radius", "calibration.marker", default.radius_m, 0.002, 0.03
            ),
        ),
        grid_n=read.integer(t, "grid_n", "calibration", 3, low=2),
        rest_frames=read.integer(t, "rest_frames", "calibration", 5, low=1),
        move_s=read.number(t, "move_s", "calibration", 0.5, 0.05, 10.0),
        grids=grids,
    )


def _object(read: TomlFields, t: Mapping[str, Any]) -> tuple[specs.ObjectSpec, ObjectStart]:
    size = read.vector(t, "size", "object", 3)
    if min(size) <= 0 or sorted(size)[1] > GRIPPER_MAX_OPENING_M - 0.01:
        raise read.fail("object.size", "positive extents, two of them <= 0.07 m (gripper opening)")
    markers = tuple(
        specs.MarkerSpec(
            name=read.string(m, "name", f"object.markers[{i}]"),
            color_rgb=read.color(m, "color", f"object.markers[{i}]"),
            position_m=read.vector(m, "position", f"object.markers[{i}]", 3),
        )
        for i, m in enumerate(read.tables(t, "markers", "object"))
    )
    _check_unique(read, [m.name for m in markers], "object.markers", at_least=3)
    start = read.table(t, "start", "object")
    default = specs.ObjectSpec("box", size, 0.2, markers)
    obj = specs.ObjectSpec(
        shape="box",
        size_m=size,
        mass_kg=read.number(t, "mass", "object", default.mass_kg, low=1e-3),
        markers=markers,
        color_rgb=read.color(t, "color", "object", list(default.color_rgb)),
        marker_radius_m=read.number(
            t, "marker_radius", "object", default.marker_radius_m, 0.002, 0.03
        ),
    )
    return obj, ObjectStart(
        xy_m=read.vector(start, "position", "object.start", 2),
        yaw_deg=read.number(start, "yaw", "object.start", 0.0),
    )


def _hand(read: TomlFields, t: Mapping[str, Any]) -> specs.HandSpec:
    markers = tuple(
        specs.MarkerSpec(
            name=read.string(m, "name", f"hand.markers[{i}]", choices=HAND_MARKER_PLACES),
            color_rgb=read.color(m, "color", f"hand.markers[{i}]"),
        )
        for i, m in enumerate(read.tables(t, "markers", "hand"))
    )
    _check_unique(read, [m.name for m in markers], "hand.markers", at_least=1)
    radius = read.number(t, "marker_radius", "hand", 0.007, 0.002, 0.03)
    out, up = read.vector(t, "tip_marker", "hand", 2, [FINGER_RADIUS_M + radius, 0.012])
    return specs.HandSpec(
        markers=markers,
        geometry=specs.HandGeometry(out, up, wrist_marker_m(radius), FINGER_RADIUS_M),
        marker_radius_m=radius,
        skin_color_rgb=read.color(t, "skin_color", "hand", [225, 180, 150]),
        approach_opening_m=read.number(t, "approach_opening", "hand", 0.0, 0.0, 0.05),
    )


def wrist_marker_m(marker_radius_m: float) -> tuple[float, float]:
    """The simulated hand's wrist marker, (forward, up) from the fingertips' midpoint: resting
    on the back of the palm, 1 cm in front of its rear edge."""
    wrist = PALM_CENTRE_M + np.array([0.01 - PALM_HALF_M[0], 0.0, PALM_HALF_M[2] + marker_radius_m])
    return float(wrist[0]), float(wrist[2])


def _demo(read: TomlFields, t: Mapping[str, Any], where: str, obj: specs.ObjectSpec) -> DemoSpec:
    steps = tuple(
        _step(read, s, f"{where}.steps[{i}]", obj)
        for i, s in enumerate(read.tables(t, "steps", where))
    )
    return DemoSpec(name=read.string(t, "name", where), steps=steps)


def _step(read: TomlFields, t: Mapping[str, Any], where: str, obj: specs.ObjectSpec) -> Step:
    kind = read.string(t, "kind", where, choices=STEP_KINDS)
    if kind == "rest":
        return Step(kind=kind, frames=read.integer(t, "frames", where, low=1))
    common = {
        "kind": kind,
        "duration_s": read.number(t, "duration", where, low=0.2, high=60.0),
        "to_xy_m": read.vector(t, "to", where, 2),
    }
    if kind == "slide":
        return Step(**common, turn_deg=read.number(t, "turn", where, 0.0))
    axis = read.string(t, "grasp", where, "y", ("x", "y", "z"))
    if obj.size_m["xyz".index(axis)] > GRIPPER_MAX_OPENING_M - 0.01:
        raise read.fail(join(where, "grasp"), "an object axis no wider than 0.07 m")
    via = read.value(
        t, "via", where, "an array of [x, y, z] points", lambda v: isinstance(v, list), []
    )
    return Step(
        **common,
        rotate_deg=read.vector(t, "rotate", where, 3, [0.0, 0.0, 0.0]),
        lift_m=read.number(t, "lift", where, 0.1, low=0.02, high=0.5),
        via_m=tuple(read.vector({"via": v}, "via", where, 3) for v in via),
        grasp_axis="xyz".index(axis),
        grasp_offset_m=read.number(t, "grasp_offset", where, 0.0),
        grasp_height_m=read.number(t, "grasp_height", where, 0.0),
    )
