"""The scene's files: scene.toml (the pipeline's input) and truth/ (for grading only)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.io import write_csv, write_json, write_text
from workbench.scene.sections import gripper_fields
from workbench.simulation.camera import PIXEL_CONVENTION, Camera
from workbench.simulation.recipe import STOCK_TABLE_HEIGHT_M, STOCK_TABLE_SIZE_M, Recipe
from workbench.simulation.record import Visibility
from workbench.vision.charuco import TIMESTAMP_COLUMNS
from workbench.vision.lens import camera_to_dict

DECIMALS = 7


def _round(values: np.ndarray | Sequence[float]) -> list[float]:
    return [round(float(v), DECIMALS) + 0.0 for v in np.ravel(values)]


def _matrix(T: np.ndarray) -> list[list[float]]:
    return [_round(row) for row in T]


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(round(value, DECIMALS))
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    return "[" + ", ".join(_toml_value(v) for v in value) + "]"


def _toml_table(name: str, fields: Mapping[str, Any]) -> str:
    lines = [f"[{name}]"] if name else []
    for key, value in fields.items():
        if isinstance(value, list) and value and isinstance(value[0], Mapping):
            items = "".join(f"  {_toml_value(v)},\n" for v in value)
            lines.append(f"{key} = [\n{items}]")
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def _hand_geometry(recipe: Recipe) -> dict[str, Any]:
    """The [hand.geometry] of workbench.robotics.hand: where the simulated hand's markers sit."""
    geometry = recipe.hand.geometry
    return {
        "tip_marker_out": geometry.tip_marker_out_m,
        "tip_marker_up": geometry.tip_marker_up_m,
        "wrist_marker": _round(geometry.wrist_marker_m),
        "finger_radius": geometry.finger_radius_m,
    }


def _shared_hand_link(recipe: Recipe) -> dict[str, str]:
    """The calibration marker's `link` when every robot's hand is the same link (else none:
    each robot's gripper names its own)."""
    links = {robot.gripper.hand_link for robot in recipe.robots}
    return {"link": links.pop()} if len(links) == 1 else {}


def scene_toml(recipe: Recipe) -> str:
    """The scene.toml of the DESIGN.md contract for a recipe (what the pipeline may know)."""
    c, o = recipe.calibration, recipe.object
    parts = [
        f"# Synthetic scene rendered from the recipe {recipe.path.name} (workbench.simulation).\n"
        + _toml_table("", {"name": recipe.name}),
        _toml_table(
            "cameras", {"names": [cam.name for cam in recipe.cameras], "fps": recipe.video.fps}
        ),
        _toml_table(
            "calibration",
            {
                "reference_robot": c.reference_robot,
                "marker": {
                    "color": list(c.marker.color_rgb),
                    "radius": c.marker.radius_m,
                    "offset": list(c.marker.position_m),
                    **_shared_hand_link(recipe),
                },
            },
        ),
        _toml_table(
            "object",
            {
                "shape": "box",
                "size": list(o.size_m),
                "mass": o.mass_kg,
                "color": list(o.color_rgb),
                "marker_radius": o.marker_radius_m,
                "markers": [
                    {"name": m.name, "color": list(m.color_rgb), "position": list(m.position_m)}
                    for m in o.markers
                ],
            },
        ),
    ]
    if recipe.hand is not None:
        markers = [{"name": m.name, "color": list(m.color_rgb)} for m in recipe.hand.markers]
        parts.append(_toml_table("hand", {"markers": markers, "geometry": _hand_geometry(recipe)}))
    parts += [
        "[[robots]]\n"
        + _toml_table("", {"name": r.name, "urdf": r.urdf_name, **gripper_fields(r.gripper)})
        for r in recipe.robots
    ]
    cell: dict[str, Any] = {
        "table": {
            "height": STOCK_TABLE_HEIGHT_M,
            "size": list(STOCK_TABLE_SIZE_M),
            "center": list(recipe.cell.table_center_xy_m),
        }
    }
    for name, placement in recipe.cell.robots.items():
        cell[f"robots.{name}"] = {
            "base_position": list(placement.base_position_m),
            "base_rpy": list(placement.base_rpy_deg),
            "joint_offsets": list(placement.joint_offsets_deg),
        }
    parts.append(_toml_table("cell", cell))
    return "\n".join(parts)


def write_cameras_json(
    path: Path,
    cameras: list[Camera],
    fps: float,
    T_world_from_robots: dict[str, np.ndarray],
    reference: str,
) -> None:
    """truth/cameras.json: per camera image size, true P (world, each robot, reference: the
    pinhole part), the true lens model (K, distortion, world-to-camera pose, OpenCV style)
    and the start offset and exposure (frames)."""
    entries = {}
    for camera in cameras:
        P = camera.P_world()
        entries[camera.name] = {
            "width": camera.width_px,
            "height": camera.height_px,
            "fps": fps,
            "P_world": _matrix(P),
            "P_ref": _matrix(P @ T_world_from_robots[reference]),
            "P_robot": {name: _matrix(P @ T) for name, T in T_world_from_robots.items()},
            "eye_world": list(camera.eye_m),
            "target_world": list(camera.target_m),
            "up_world": list(camera.up),
            "fov_vertical_deg": camera.fov_deg,
            "focal_px": camera.focal_px(),
            "lens": camera_to_dict(camera.lens_camera()),
            "start_offset_frames": camera.sensor.start_offset_frames,
            "exposure_frames": camera.sensor.exposure_frames,
        }
    write_json(path, {"pixel_convention": PIXEL_CONVENTION, "cameras": entries})


def write_robots_json(
    path: Path, recipe: Recipe, T_world_from_robots: dict[str, np.ndarray]
) -> None:
    """truth/robots.json: true base transforms (world, reference) and injected joint offsets."""
    T_ref_from_world = np.linalg.inv(T_world_from_robots[recipe.calibration.reference_robot])
    robots = {
        r.name: {
            "urdf": r.urdf_name,
            "T_world_from_robot": _matrix(T_world_from_robots[r.name]),
            "T_ref_from_robot": _matrix(T_ref_from_world @ T_world_from_robots[r.name]),
            "joint_offsets_deg": list(recipe.cell.robots[r.name].joint_offsets_deg),
            "marker_offset_m": list(recipe.calibration.marker.position_m),
            "marker_link": r.gripper.hand_link,
        }
        for r in recipe.robots
    }
    write_json(path, {"reference_robot": recipe.calibration.reference_robot, "robots": robots})


def write_scene_json(path: Path, recipe: Recipe, T_ref_from_world: np.ndarray) -> None:
    """truth/scene.json: table plane [nx, ny, nz, d] (n . x + d = 0) in the reference frame."""
    normal_ref = T_ref_from_world[:3, :3] @ np.array([0.0, 0.0, 1.0])
    point_ref = T_ref_from_world @ np.array([0.0, 0.0, STOCK_TABLE_HEIGHT_M, 1.0])
    plane = [*normal_ref, -normal_ref @ point_ref[:3]]
    write_json(
        path,
        {
            "name": recipe.name,
            "seed": recipe.seed,
            "frame": f"reference robot '{recipe.calibration.reference_robot}' true base frame, m",
            "table_plane_ref": _round(plane),
            "table_plane_world": [0.0, 0.0, 1.0, -STOCK_TABLE_HEIGHT_M],
            "T_ref_from_world": _matrix(T_ref_from_world),
        },
    )


def write_poses_csv(path: Path, T_ref_from_object: np.ndarray, fps: float) -> None:
    """poses.csv: frame,t,x,y,z,qx,qy,qz,qw (reference frame, m, s, scipy quaternion)."""
    quats = Rotation.from_matrix(T_ref_from_object[:, :3, :3]).as_quat()
    rows = [
        [f, round(f / fps, 6), *_round(T[:3, 3]), *_round(q)]
        for f, (T, q) in enumerate(zip(T_ref_from_object, quats, strict=True))
    ]
    write_csv(path, ["frame", "t", "x", "y", "z", "qx", "qy", "qz", "qw"], rows)


def write_labels_csv(path: Path, labels: list[str]) -> None:
    """labels.csv: frame,kind (rest | constrained | unconstrained)."""
    write_csv(path, ["frame", "kind"], list(enumerate(labels)))


def write_markers_csv(
    path: Path, names: list[str], centres_m: np.ndarray, shown: np.ndarray, T_from_world: np.ndarray
) -> None:
    """markers.csv: frame,marker,x,y,z of every marker present in the scene at that frame."""
    homogeneous = np.concatenate([centres_m, np.ones((*centres_m.shape[:2], 1))], axis=2)
    local = homogeneous @ T_from_world.T
    rows = [
        [f, name, *_round(local[f, m, :3])]
        for f in range(len(centres_m))
        for m, name in enumerate(names)
        if shown[f, m]
    ]
    write_csv(path, ["frame", "marker", "x", "y", "z"], rows)


GRIPPER_HEADER = ["frame", "x", "y", "z", "ax", "ay", "az", "cx", "cy", "cz", "opening"]


def write_gripper_csv(
    path: Path,
    T_world_from_hand: list[np.ndarray | None],
    wrist_world_m: list[np.ndarray | None],
    openings_m: np.ndarray,
    T_ref_from_world: np.ndarray,
) -> None:
    """gripper.csv: frame, tool point x,y,z, approach axis ax,ay,az (from the wrist marker to
    the tool point), closing axis cx,cy,cz (thumb to index), opening (m between the
    fingertips' surfaces), reference frame, for every frame the hand is in the scene."""
    rows = []
    for frame, (T, wrist) in enumerate(zip(T_world_from_hand, wrist_world_m, strict=True)):
        if T is None:
            continue
        hand = T_ref_from_world @ T
        tool = hand[:3, 3]
        wrist_ref = (T_ref_from_world @ np.r_[wrist, 1.0])[:3]
        approach = (tool - wrist_ref) / np.linalg.norm(tool - wrist_ref)
        rows.append(
            [frame, *_round(tool), *_round(approach), *_round(hand[:3, 1]), openings_m[frame]]
        )
    write_csv(path, GRIPPER_HEADER, rows)


def write_visibility_csv(path: Path, rows: list[Visibility]) -> None:
    """visibility.csv: frame,camera,marker,u,v,visible,fraction (true pixel of the centre,
    0/1, and the fraction of the unoccluded disc that shows)."""
    write_csv(
        path,
        ["frame", "camera", "marker", "u", "v", "visible", "fraction"],
        [
            [
                r.frame,
                r.camera,
                r.marker,
                round(r.u_px, 4),
                round(r.v_px, 4),
                int(r.visible),
                round(r.fraction, 3),
            ]
            for r in rows
        ],
    )


def write_calibration_truth(
    folder: Path, true_marker_m: np.ndarray, rest_index: np.ndarray, rows: list[Visibility]
) -> None:
    """truth/calibration/<robot>/: markers.csv (frame,x,y,z,rest; robot frame) and visibility."""
    write_csv(
        folder / "markers.csv",
        ["frame", "x", "y", "z", "rest"],
        [
            [f, *_round(m), int(r >= 0)]
            for f, (m, r) in enumerate(zip(true_marker_m, rest_index, strict=True))
        ],
    )
    write_visibility_csv(folder / "visibility.csv", rows)


def write_robot_csv(path: Path, reported_m: np.ndarray, rest_index: np.ndarray) -> None:
    """robot.csv: frame,x,y,z for every rest frame, as the robot reports (robot frame, m)."""
    rows = [
        [f, *_round(m)]
        for f, (m, r) in enumerate(zip(reported_m, rest_index, strict=True))
        if r >= 0
    ]
    write_csv(path, ["frame", "x", "y", "z"], rows)


def write_scene_toml(path: Path, recipe: Recipe) -> None:
    """scene.toml for a recipe."""
    write_text(path, scene_toml(recipe))


def write_timestamps_csv(path: Path, cameras: list[Camera], frame_count: int, fps: float) -> None:
    """timestamps.csv beside a recording (docs/scene-format.md): sync_index,cam_id,frame_time,
    each camera's frame k captured at (k + its start offset) / fps, s."""
    rows = [
        [frame, camera.name, round((frame + camera.sensor.start_offset_frames) / fps, 9)]
        for frame in range(frame_count)
        for camera in cameras
    ]
    write_csv(path, list(TIMESTAMP_COLUMNS), rows)
