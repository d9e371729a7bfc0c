"""scene.toml's sections read into spec objects (`workbench.scene.specs`), every field checked.

Each reader raises the file's error naming the field and what was expected; optional fields
get their documented defaults (docs/scene-format.md).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.geometry import transform_from_rotation_translation
from workbench.scene import specs
from workbench.scene.fields import MISSING, TomlFields, join
from workbench.scene.names import is_plain_name
from workbench.urdf import (
    MOVABLE_JOINT_TYPES,
    UrdfError,
    UrdfModel,
    find_urdf,
    read_urdf,
    stays_inside,
)
from workbench.vision.charuco import BOARD_FIELDS, Board, board_from_mapping, read_board

URDF_EXPECTED = "a URDF (XML whose root is <robot>, with at least one <link>)"
MARKER_SPREAD_M = 1e-3
"""The least spread (m, second singular value of the centred positions) of object markers
off one line."""
PLAIN_NAME_EXPECTED = "a plain file name (letters, digits, '_', '.', '-'; not first '.' or '-')"


def unique_names(
    fields: TomlFields, items: list[dict], path: str, plain: bool = False
) -> list[str]:
    """The `name` of each table of an array, refused when one repeats; when `plain`, each is
    also a plain file name (it names a folder or a video)."""
    names = [fields.string(item, "name", f"{path}[{i}]") for i, item in enumerate(items)]
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise fields.fail(path, f"unique names, found {repeated} more than once")
    for i, name in enumerate(names):
        if plain and not is_plain_name(name):
            raise fields.fail(f"{path}[{i}].name", PLAIN_NAME_EXPECTED, name)
    return names


def read_markers(
    fields: TomlFields, items: list[dict], path: str, with_position: bool
) -> tuple[specs.MarkerSpec, ...]:
    """An array of markers: name and colour, and the position when `with_position`."""
    names = unique_names(fields, items, path)
    return tuple(
        specs.MarkerSpec(
            name=name,
            color_rgb=fields.color(item, "color", f"{path}[{i}]"),
            position_m=fields.vector(item, "position", f"{path}[{i}]", 3)
            if with_position
            else None,
        )
        for i, (name, item) in enumerate(zip(names, items, strict=True))
    )


def read_calibration_marker(
    fields: TomlFields, calibration: Mapping[str, Any], robots: Mapping[str, specs.RobotSpec]
) -> specs.RobotMarkerSpec:
    """`[calibration] marker`: colour, and the optional offset in the hand link, radius and
    the hand link's name (a link of every robot's URDF)."""
    marker = fields.table(calibration, "marker", "calibration")
    where = "calibration.marker"
    default = specs.RobotMarkerSpec("calibration", (0, 0, 0), (0.0, 0.0, 0.15))
    link = fields.string(marker, "link", where, None)
    for robot in robots.values() if link is not None else ():
        links = read_urdf(robot.urdf).links
        if link not in links:
            expected = f"a link of {robot.urdf_name} (robot '{robot.name}'), one of {list(links)}"
            raise fields.fail(f"{where}.link", expected, link)
    return specs.RobotMarkerSpec(
        "calibration",
        fields.color(marker, "color", where),
        fields.vector(marker, "offset", where, 3, default=default.position_m),
        radius_m=fields.number(marker, "radius", where, default.radius_m, positive=True),
        link=link,
    )


def read_object(fields: TomlFields, settings: Mapping[str, Any]) -> specs.ObjectSpec:
    """`[object]`: the box, its mass, markers and the optional colour and marker radius."""
    table = fields.table(settings, "object")
    shape = fields.string(table, "shape", "object", choices=("box",))
    size = fields.vector(table, "size", "object", 3)
    if min(size) <= 0:
        raise fields.fail("object.size", "3 positive extents in metres", list(size))
    markers = read_markers(
        fields, fields.tables(table, "markers", "object", 3), "object.markers", with_position=True
    )
    _check_spread(fields, markers)
    _check_on_the_box(fields, markers, size)
    default = specs.ObjectSpec(shape, size, 1.0, markers)
    return specs.ObjectSpec(
        shape,
        size,
        fields.number(table, "mass", "object", positive=True),
        markers,
        color_rgb=fields.color(table, "color", "object", default.color_rgb),
        marker_radius_m=fields.number(
            table, "marker_radius", "object", default.marker_radius_m, positive=True
        ),
    )


def _check_spread(fields: TomlFields, markers: tuple[specs.MarkerSpec, ...]) -> None:
    """Refuse object markers all on one line (or one point): they cannot fix a pose."""
    positions = np.array([marker.position_m for marker in markers])
    spread = np.linalg.svd(positions - positions.mean(axis=0), compute_uv=False)
    if spread[1] < MARKER_SPREAD_M:
        found = [list(marker.position_m) for marker in markers]
        raise fields.fail("object.markers", "positions not all on one line", found)


def _check_on_the_box(
    fields: TomlFields, markers: tuple[specs.MarkerSpec, ...], size_m: specs.Vector3
) -> None:
    """Refuse a marker farther off the box's surface than the box's largest extent."""
    for i, marker in enumerate(markers):
        outside = np.maximum(np.abs(marker.position_m) - np.array(size_m) / 2, 0.0)
        if np.linalg.norm(outside) > max(size_m):
            expected = (
                f"a position on or near the box of size {list(size_m)} (m, object frame; at most "
                f"{max(size_m)} m off its surface)"
            )
            raise fields.fail(f"object.markers[{i}].position", expected, list(marker.position_m))


def read_hand(fields: TomlFields, settings: Mapping[str, Any]) -> specs.HandSpec | None:
    """The optional `[hand]`: its markers and `[hand.geometry]` (None without the section)."""
    table = fields.table(settings, "hand", default=None)
    if table is None:
        return None
    markers = read_markers(
        fields, fields.tables(table, "markers", "hand", 1), "hand.markers", with_position=False
    )
    return specs.HandSpec(
        markers, _read_geometry(fields, fields.table(table, "geometry", "hand", {}))
    )


def _read_geometry(fields: TomlFields, table: Mapping[str, Any]) -> specs.HandGeometry:
    default, where = specs.HandGeometry(), "hand.geometry"
    return specs.HandGeometry(
        tip_marker_out_m=fields.number(table, "tip_marker_out", where, default.tip_marker_out_m),
        tip_marker_up_m=fields.number(table, "tip_marker_up", where, default.tip_marker_up_m),
        wrist_marker_m=fields.vector(table, "wrist_marker", where, 2, default.wrist_marker_m),
        finger_radius_m=fields.number(
            table, "finger_radius", where, default.finger_radius_m, positive=True
        ),
    )


def read_robots(
    fields: TomlFields, settings: Mapping[str, Any], root: Path, folders: Sequence[Path]
) -> dict[str, specs.RobotSpec]:
    """`[[robots]]`: at least one, unique names, each URDF found beside scene.toml or in one
    of the model `folders`."""
    items = fields.tables(settings, "robots", "", 1)
    names = unique_names(fields, items, "robots", plain=True)
    robots = {}
    for i, (name, item) in enumerate(zip(names, items, strict=True)):
        urdf, given = _read_urdf(fields, item, f"robots[{i}]", root, folders)
        gripper = read_gripper(fields, item, f"robots[{i}]", urdf, given)
        robots[name] = specs.RobotSpec(name, urdf, given, gripper)
    return robots


GRIPPER_EXPECTED = (
    f"a gripper preset (one of {sorted(specs.GRIPPER_PRESETS)}) or a table of the gripper's "
    "fields (docs/scene-format.md)"
)
GRIPPER_FIELDS = {
    "hand": "hand_link",
    "finger": "finger_link",
    "finger_joints": "finger_joints",
    "finger_open": "finger_open",
    "finger_closed": "finger_closed",
    "max_opening": "max_opening_m",
    "tool": "tool_link",
    "tool_offset": "tool_offset_m",
    "home": "home_deg",
    "finger_driven": "finger_driven",
    "finger_effort": "finger_effort_per_n",
}
"""A `gripper` table's keys and the GripperSpec fields they fill."""


def gripper_fields(gripper: specs.GripperSpec) -> dict[str, Any]:
    """A robot's `gripper` as scene.toml writes it: nothing for the default (the Panda's), a
    preset's name, or the table of every field."""
    if gripper == specs.PANDA_GRIPPER:
        return {}
    if gripper.preset is not None and gripper == specs.GRIPPER_PRESETS[gripper.preset]:
        return {"gripper": gripper.preset}
    table = {key: getattr(gripper, attribute) for key, attribute in GRIPPER_FIELDS.items()}
    return {"gripper": {key: list(v) if isinstance(v, tuple) else v for key, v in table.items()}}


def read_gripper(
    fields: TomlFields, item: Mapping[str, Any], where: str, urdf: Path, urdf_name: str
) -> specs.GripperSpec:
    """A robot's optional `gripper`: a preset's name, or a table of fields starting from its
    `preset` (without one, every field that `_gripper_field` gives no default is required);
    checked against the URDF. Absent: the first preset that fits the URDF, else the Panda's
    (a model without a gripper, which no stage that moves it accepts)."""
    model = read_urdf(urdf)
    given = fields.value(
        item, "gripper", where, GRIPPER_EXPECTED, lambda v: isinstance(v, str | Mapping), None
    )
    if given is None:
        fitting = (
            g
            for g in specs.GRIPPER_PRESETS.values()
            if _gripper_problem(g, model, urdf_name) is None
        )
        return next(fitting, specs.PANDA_GRIPPER)
    if isinstance(given, str):
        if given not in specs.GRIPPER_PRESETS:
            raise fields.fail(join(where, "gripper"), GRIPPER_EXPECTED, given)
        _check_gripper(
            fields, join(where, "gripper"), specs.GRIPPER_PRESETS[given], model, urdf_name
        )
        return specs.GRIPPER_PRESETS[given]
    where = join(where, "gripper")
    preset = fields.string(given, "preset", where, None, choices=tuple(specs.GRIPPER_PRESETS))
    base = specs.GRIPPER_PRESETS.get(preset)
    found = {
        attribute: _gripper_field(fields, given, where, key, base)
        for key, attribute in GRIPPER_FIELDS.items()
    }
    if found["finger_closed"] is None:
        found["finger_closed"] = (0.0,) * len(found["finger_joints"])
    overridden = any(key in given for key in GRIPPER_FIELDS)
    gripper = specs.GripperSpec(**found, preset=None if overridden else preset)
    _check_gripper(fields, where, gripper, model, urdf_name)
    return gripper


def _gripper_field(
    fields: TomlFields,
    table: Mapping[str, Any],
    where: str,
    key: str,
    base: specs.GripperSpec | None,
) -> Any:
    """One field of a `gripper` table; its default the preset's, else none (required), except
    `finger_closed` (None: all 0), `tool_offset` (0), `finger_driven` (none named: all) and
    `finger_effort` (1)."""
    fallback = {
        "finger_closed": None,
        "tool_offset": 0.0,
        "finger_driven": (),
        "finger_effort": 1.0,
    }.get(key, MISSING)
    default = fallback if base is None else getattr(base, GRIPPER_FIELDS[key])
    if key in ("hand", "finger", "tool"):
        return fields.string(table, key, where, default)
    if key in ("finger_joints", "finger_driven"):
        names = fields.value(
            table,
            key,
            where,
            "an array of joint names",
            lambda v: isinstance(v, list) and v and all(isinstance(n, str) for n in v),
            default,
        )
        return tuple(names)
    if key in ("max_opening", "tool_offset", "finger_effort"):
        return fields.number(table, key, where, default, positive=key != "tool_offset")
    return fields.vector(table, key, where, None, default)


def _check_gripper(
    fields: TomlFields,
    where: str,
    gripper: specs.GripperSpec,
    model: UrdfModel,
    urdf_name: str,
) -> None:
    """Refuse a gripper that does not fit the URDF (`_gripper_problem`)."""
    problem = _gripper_problem(gripper, model, urdf_name)
    if problem is not None:
        key, expected, found = problem
        raise fields.fail(join(where, key), expected, found)


def _gripper_problem(
    gripper: specs.GripperSpec, model: UrdfModel, urdf_name: str
) -> tuple[str, str, Any] | None:
    """The first misfit of a gripper and a URDF (its key, what was expected, what was found):
    a link or finger joint the URDF lacks, or finger positions and a rest posture that do not
    match the finger joints and the arm joints in number; None when it fits."""
    for key in ("hand", "finger", "tool"):
        name = getattr(gripper, GRIPPER_FIELDS[key])
        if name not in model.links:
            return key, f"a link of {urdf_name}, one of {list(model.links)}", name
    movable = [joint.name for joint in model.joints if joint.type in MOVABLE_JOINT_TYPES]
    if not set(gripper.finger_joints) <= set(movable):
        return (
            "finger_joints",
            f"movable joints of {urdf_name}, among {movable}",
            list(gripper.finger_joints),
        )
    if not set(gripper.finger_driven) <= set(gripper.finger_joints):
        expected = f"finger joints among {list(gripper.finger_joints)}"
        return "finger_driven", expected, list(gripper.finger_driven)
    count = len(gripper.finger_joints)
    for key in ("finger_open", "finger_closed"):
        if len(getattr(gripper, key)) != count:
            return key, f"{count} positions, one per finger joint", list(getattr(gripper, key))
    if any(o == c for o, c in zip(gripper.finger_open, gripper.finger_closed, strict=True)):
        expected = "open positions other than the closed ones (each finger joint moves)"
        return "finger_open", expected, list(gripper.finger_open)
    arm = model.arm_joints(gripper.finger_joints)
    if len(gripper.home_deg) != len(arm):
        expected = f"{len(arm)} angles (deg), one per arm joint of {urdf_name} {list(arm)}"
        return "home", expected, list(gripper.home_deg)
    return None


def _read_urdf(
    fields: TomlFields, item: Mapping[str, Any], where: str, root: Path, folders: Sequence[Path]
) -> tuple[Path, str]:
    """A robot's `urdf`: found inside the scene folder or a model folder, and a URDF."""
    given = fields.string(item, "urdf", where)
    places = f"{fields.file.name} or inside {', '.join(map(str, folders)) or '-'}"
    if not stays_inside(given):
        expected = f"a URDF path relative to {places}, not leaving it (no absolute path or '..')"
        raise fields.fail(f"{where}.urdf", expected, given)
    urdf = find_urdf(given, root, folders)
    if urdf is None:
        raise fields.fail(f"{where}.urdf", f"a URDF path relative to {places}", given)
    try:
        read_urdf(urdf)
    except UrdfError as error:
        raise fields.fail(f"{where}.urdf", f"{URDF_EXPECTED}; {urdf} {error}") from None
    return urdf, given


def read_cell(
    fields: TomlFields, settings: Mapping[str, Any], robots: Mapping[str, specs.RobotSpec]
) -> specs.CellSpec | None:
    """The optional `[cell]`: the table and a placement for every robot."""
    table = fields.table(settings, "cell", default=None)
    if table is None:
        return None
    top = fields.table(table, "table", "cell")
    placements = fields.table(table, "robots", "cell")
    return specs.CellSpec(
        table_height_m=fields.number(top, "height", "cell.table", positive=True),
        table_size_m=_table_size(fields, top),
        robots={name: _read_placement(fields, placements, robot) for name, robot in robots.items()},
        table_center_xy_m=fields.vector(top, "center", "cell.table", 2, specs.TABLE_CENTER_XY_M),
    )


def _table_size(fields: TomlFields, table: Mapping[str, Any]) -> tuple[float, float]:
    size = fields.vector(table, "size", "cell.table", 2)
    if min(size) <= 0:
        raise fields.fail("cell.table.size", "2 positive extents in metres", list(size))
    return size


def _read_placement(
    fields: TomlFields, placements: Mapping[str, Any], robot: specs.RobotSpec
) -> specs.RobotPlacement:
    table = fields.table(placements, robot.name, "cell.robots")
    where = f"cell.robots.{robot.name}"
    default = specs.RobotPlacement((0.0, 0.0, 0.0))
    return specs.RobotPlacement(
        base_position_m=fields.vector(table, "base_position", where, 3),
        base_rpy_deg=fields.vector(table, "base_rpy", where, 3, default.base_rpy_deg),
        joint_offsets_deg=_joint_vector(fields, table, where, "joint_offsets", robot, ()),
        home_deg=_joint_vector(fields, table, where, "home", robot, robot.gripper.home_deg),
    )


def _joint_vector(
    fields: TomlFields,
    table: Mapping[str, Any],
    where: str,
    key: str,
    robot: specs.RobotSpec,
    default: tuple[float, ...],
) -> tuple[float, ...]:
    """Angles (deg), one per arm joint of the robot's URDF (its movable joints but the
    fingers); `default` when absent."""
    angles = fields.vector(table, key, where, None, default)
    count = len(read_urdf(robot.urdf).arm_joints(robot.gripper.finger_joints))
    if angles and len(angles) != count:
        expected = f"{count} angles (deg), one per arm joint of {robot.urdf_name}"
        raise fields.fail(f"{where}.{key}", expected, list(angles) if key in table else MISSING)
    return angles


REACH_MARGIN = 1.1
"""How far beyond a robot's reach a robot.csv position may be (a factor), for rounding."""


def robot_reach_m(robot: specs.RobotSpec, marker: specs.RobotMarkerSpec) -> float:
    """How far from its base (m) a robot can carry the calibration marker: its URDF's reach to
    the marker's link (any link when not named), plus the marker's offset, with a margin."""
    arm = read_urdf(robot.urdf).reach_m(marker.link)
    return REACH_MARGIN * (arm + math.dist(marker.position_m, (0.0, 0.0, 0.0)))


def check_markers_apart(
    fields: TomlFields, obj: specs.ObjectSpec, hand: specs.HandSpec | None
) -> None:
    """Refuse a hand marker named as an object marker (their tracks are kept by name), and two
    markers of one colour (the trackers tell markers apart by colour)."""
    hand_markers = hand.markers if hand else ()
    shared = sorted({m.name for m in hand_markers} & {m.name for m in obj.markers})
    if shared:
        raise fields.fail("hand.markers", "names other than the object markers'", shared)
    places = [(f"object.markers[{i}]", m) for i, m in enumerate(obj.markers)]
    places += [(f"hand.markers[{i}]", m) for i, m in enumerate(hand_markers)]
    colours: dict[specs.Color, str] = {}
    for path, marker in places:
        taken = colours.setdefault(marker.color_rgb, marker.name)
        if taken != marker.name:
            found = f"found {list(marker.color_rgb)}, the colour of '{taken}'"
            raise fields.fail(f"{path}.color", f"a colour no other marker has, {found}")


@dataclass(frozen=True)
class BoardSpec:
    """`[calibration.board]`: the ChArUco board of the `calibration/board/` recording, and
    how its frame is tied to the reference robot's (`tie`): by the robot's hand-marker grid
    (`grid_points`, the first so many grid points of its calibration recording; None: all),
    or by the board lying at `T_ref_from_board` (4x4, the reference robot's frame from the
    board's) in frame `pose_frame` of the first camera's board video."""

    board: Board
    tie: str
    grid_points: int | None = None
    pose_frame: int = 0
    T_ref_from_board: np.ndarray | None = None


BOARD_TIES = ("grid", "pose")
MIN_GRID_TIE_POINTS = 3  # a robot's frame is fitted to 3 or more points


def read_calibration_board(
    fields: TomlFields, calibration: Mapping[str, Any], root: Path
) -> BoardSpec | None:
    """The optional `[calibration.board]`: the board file (`file`, relative to the scene
    folder) or its fields in the section itself, and the tie to the robot's frame."""
    where = "calibration.board"
    table = fields.table(calibration, "board", "calibration", default=None)
    if table is None:
        return None
    known = fields.known.setdefault(where, set())
    file = fields.string(table, "file", where, default=None)
    inline = sorted(set(table) & {*BOARD_FIELDS, "inverted"})
    if file is not None and inline:
        raise fields.fail(where, "either `file` or the board's fields, not both", inline)
    if file is None:
        known.update(BOARD_FIELDS, {"inverted"})
        board = board_from_mapping(table, f"{fields.file}, [{where}]")
    else:
        board = read_board(root / file)
    tie = fields.string(table, "tie", where, default="grid", choices=BOARD_TIES)
    if tie == "grid":
        count = fields.value(
            table,
            "grid_points",
            where,
            f"an integer >= {MIN_GRID_TIE_POINTS}",
            lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= MIN_GRID_TIE_POINTS,
            default=None,
        )
        return BoardSpec(board, tie, count)
    rpy = fields.vector(table, "pose_rotation_rpy_deg", where, 3, default=(0.0, 0.0, 0.0))
    rotation = Rotation.from_euler("xyz", rpy, degrees=True).as_matrix()
    translation = fields.vector(table, "pose_translation", where, 3)
    return BoardSpec(
        board,
        tie,
        pose_frame=fields.integer(table, "pose_frame", where, default=0),
        T_ref_from_board=transform_from_rotation_translation(rotation, translation),
    )
