"""Render a whole synthetic scene folder from a recipe (the DESIGN.md input contract)."""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation, Slerp

from workbench.simulation import truth
from workbench.simulation.camera import Camera
from workbench.simulation.cell import (
    FINGER_RADIUS_M,
    HIDDEN_POSITION_M,
    Cell,
    CellConfig,
    UnreachableError,
    build_cell,
    hand_part_poses,
)
from workbench.simulation.paths import (
    ObjectPath,
    PathError,
    calibration_trajectory,
    grid_points_m,
    hand_path,
    object_path,
)
from workbench.simulation.recipe import STOCK_TABLE_HEIGHT_M, Recipe, RecipeError, load_recipe
from workbench.simulation.record import TrackedMarker, record

CALIBRATION_GRIPPER_OPENING_M = 0.0
Progress = Callable[[str, int, int], None]
R_ROBOT_FROM_HAND_DOWN = Rotation.from_euler("xyz", [180.0, 0.0, 0.0], degrees=True).as_matrix()


def simulate_scene(
    recipe_path: Path,
    out_dir: Path,
    progress: Progress | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Path:
    """Render the scene a recipe describes into `out_dir`; returns `out_dir`.

    Deterministic for the recipe's seed. Renders into a hidden sibling folder and renames it
    at the end, so an interrupted run leaves nothing that looks whole; an existing scene folder
    at `out_dir` is replaced. `overrides` sets dotted recipe fields (e.g. {"video.width": 160}).
    Raises RecipeError (a ValueError) naming the recipe file and field when the recipe is bad.
    """
    recipe = load_recipe(Path(recipe_path), overrides)
    out_dir = Path(out_dir)
    if out_dir.exists() and any(out_dir.iterdir()) and not (out_dir / "scene.toml").exists():
        raise FileExistsError(f"{out_dir} exists and is not a scene folder; not replacing it")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    partial = out_dir.parent / f".{out_dir.name}.partial-{os.getpid()}"
    shutil.rmtree(partial, ignore_errors=True)
    client = p.connect(p.DIRECT)
    try:
        cell = build_cell(CellConfig.from_recipe(recipe), client)
        try:
            _render_scene(recipe, cell, partial, progress or _quiet)
        finally:
            cell.close()
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    finally:
        p.disconnect(client)
    _replace(partial, out_dir)
    return out_dir


def _quiet(label: str, done: int, total: int) -> None:
    del label, done, total


def _replace(partial: Path, out_dir: Path) -> None:
    if out_dir.exists():
        old = out_dir.parent / f".{out_dir.name}.old-{os.getpid()}"
        out_dir.rename(old)
        partial.rename(out_dir)
        shutil.rmtree(old)
    else:
        partial.rename(out_dir)


def _render_scene(recipe: Recipe, cell: Cell, folder: Path, progress: Progress) -> None:
    """Plan every recording first (so recipe errors come before any rendering), then film."""
    trajectories = {r.name: _calibration_plan(recipe, cell, i) for i, r in enumerate(recipe.robots)}
    paths = {d.name: _demo_plan(recipe, i) for i, d in enumerate(recipe.demonstrations)}
    cameras = [Camera.from_spec(c, recipe.video) for c in recipe.cameras]
    T_world_from_robots = {name: robot.T_world_from_robot for name, robot in cell.robots.items()}
    T_ref_from_world = np.linalg.inv(T_world_from_robots[recipe.calibration.reference_robot])
    truth_dir = folder / "truth"
    truth.write_scene_toml(folder / "scene.toml", recipe)
    truth.write_cameras_json(
        truth_dir / "cameras.json",
        cameras,
        recipe.video.fps,
        T_world_from_robots,
        recipe.calibration.reference_robot,
    )
    truth.write_robots_json(truth_dir / "robots.json", recipe, T_world_from_robots)
    truth.write_scene_json(truth_dir / "scene.json", recipe, T_ref_from_world)
    for index, (name, (angles, rest_index)) in enumerate(trajectories.items()):
        _film_calibration(recipe, cell, cameras, folder, name, angles, rest_index, index, progress)
    for index, (name, path) in enumerate(paths.items()):
        seed_index = len(trajectories) + index
        _film_demo(
            recipe, cell, cameras, folder, name, path, T_ref_from_world, seed_index, progress
        )


def _calibration_plan(recipe: Recipe, cell: Cell, index: int) -> tuple[np.ndarray, np.ndarray]:
    name = recipe.robots[index].name
    c = recipe.calibration
    grid = c.grids[name]
    points = grid_points_m(np.array(grid.center_m), np.array(grid.extent_m), c.grid_n)
    try:
        return calibration_trajectory(
            cell.robots[name],
            np.radians(recipe.cell.robots[name].home_deg),
            points,
            R_ROBOT_FROM_HAND_DOWN,
            c.rest_frames,
            max(2, round(c.move_s * recipe.video.fps)),
        )
    except UnreachableError as error:
        raise RecipeError(
            recipe.path, f"robots[{index}].grid_center/grid_extent", f"a reachable grid ({error})"
        ) from None


def _demo_plan(recipe: Recipe, index: int) -> ObjectPath:
    demo = recipe.demonstrations[index]
    o = recipe.object
    try:
        return object_path(
            demo.steps,
            recipe.object_start.xy_m,
            recipe.object_start.yaw_deg,
            o.size_m,
            STOCK_TABLE_HEIGHT_M,
            recipe.video.fps,
        )
    except PathError as error:
        raise RecipeError(recipe.path, f"demonstrations[{index}].steps", str(error)) from None


def _neighbours(time: float, count: int) -> tuple[int, int, float]:
    """The frames around `time` (frames, clamped to the recording) and the weight of the later."""
    time = min(max(time, 0.0), count - 1.0)
    before = math.floor(time)
    return before, min(before + 1, count - 1), time - before


def interpolated(values: np.ndarray, time: float) -> np.ndarray:
    """Per-frame values [F, ...] at a fractional frame time, linear between frames (the
    frame's own values, unchanged, at a whole frame)."""
    before, after, weight = _neighbours(time, len(values))
    if weight == 0:
        return values[before]
    return (1 - weight) * values[before] + weight * values[after]


def interpolated_pose(poses: Sequence[np.ndarray | None], time: float) -> np.ndarray | None:
    """Per-frame 4x4 poses (None: absent) at a fractional frame time: translation linear,
    rotation spherical; the nearer frame's pose when the other is absent."""
    before, after, weight = _neighbours(time, len(poses))
    first, second = poses[before], poses[after]
    if weight == 0 or second is None or first is None:
        return first if weight < 0.5 else second
    rotations = Rotation.from_matrix(np.stack([first[:3, :3], second[:3, :3]]))
    pose = np.eye(4)
    pose[:3, :3] = Slerp([0.0, 1.0], rotations)(weight).as_matrix()
    pose[:3, 3] = (1 - weight) * first[:3, 3] + weight * second[:3, 3]
    return pose


def _at_home(recipe: Recipe, cell: Cell) -> None:
    for name, placement in recipe.cell.robots.items():
        cell.reset_robot(name, np.radians(placement.home_deg))


def _film_calibration(
    recipe: Recipe,
    cell: Cell,
    cameras: list[Camera],
    folder: Path,
    name: str,
    angles: np.ndarray,
    rest_index: np.ndarray,
    seed_index: int,
    progress: Progress,
) -> None:
    """calibration/<robot>/: both videos and robot.csv; truth/calibration/<robot>/."""
    robot = cell.robots[name]
    label = f"calibration/{name}"
    _at_home(recipe, cell)
    cell.set_carton_pose(None)
    cell.set_hand(None)

    def pose_at(time: float) -> None:
        q = interpolated(angles, time)
        cell.reset_robot(name, q, gripper_opening_m=CALIBRATION_GRIPPER_OPENING_M)
        cell.sync_markers()

    marker = TrackedMarker("marker", robot.marker_body, recipe.calibration.marker.radius_m)
    rows, _ = record(
        cell.client,
        cameras,
        recipe.lighting,
        recipe.video,
        len(angles),
        pose_at,
        folder / "calibration" / name,
        np.random.default_rng([recipe.seed, seed_index]),
        [marker],
        lambda done: progress(label, done, len(angles)),
    )
    _write_timestamps(recipe, cameras, folder / "calibration" / name, len(angles))
    reported = np.array([robot.reported_marker_m(q) for q in angles])
    true = np.array([robot.true_marker_m(q) for q in angles])
    truth.write_robot_csv(folder / "calibration" / name / "robot.csv", reported, rest_index)
    truth.write_calibration_truth(folder / "truth" / "calibration" / name, true, rest_index, rows)


def _film_demo(
    recipe: Recipe,
    cell: Cell,
    cameras: list[Camera],
    folder: Path,
    name: str,
    path: ObjectPath,
    T_ref_from_world: np.ndarray,
    seed_index: int,
    progress: Progress,
) -> None:
    """demonstrations/<demo>/: both videos; truth/<demo>/: poses, labels, markers, visibility."""
    label = f"demonstrations/{name}"
    n = len(path.labels)
    _at_home(recipe, cell)
    hand_poses, gaps_m = (
        hand_path(path, recipe.video.fps, recipe.hand.approach_opening_m)
        if recipe.hand and path.motions
        else ([None] * n, np.zeros(n))
    )

    def pose_at(time: float) -> None:
        cell.set_carton_pose(interpolated_pose(path.T_world_from_object, time))
        cell.set_hand(interpolated_pose(hand_poses, time), interpolated(gaps_m, time))
        cell.sync_markers()

    tracked = [
        TrackedMarker(m.name, cell.carton_markers[m.name], recipe.object.marker_radius_m)
        for m in recipe.object.markers
    ]
    if recipe.hand and cell.hand:
        tracked += [
            TrackedMarker(m.name, cell.hand.markers[m.name], recipe.hand.marker_radius_m)
            for m in recipe.hand.markers
        ]
    rows, centres = record(
        cell.client,
        cameras,
        recipe.lighting,
        recipe.video,
        n,
        pose_at,
        folder / "demonstrations" / name,
        np.random.default_rng([recipe.seed, seed_index]),
        tracked,
        lambda done: progress(label, done, n),
    )
    _write_timestamps(recipe, cameras, folder / "demonstrations" / name, n)
    out = folder / "truth" / name
    truth.write_poses_csv(
        out / "poses.csv", T_ref_from_world @ path.T_world_from_object, recipe.video.fps
    )
    truth.write_labels_csv(out / "labels.csv", path.labels)
    names = [m.name for m in tracked]
    shown = centres[:, :, 2] > HIDDEN_POSITION_M[2] + 1.0
    truth.write_markers_csv(out / "markers.csv", names, centres, shown, T_ref_from_world)
    present = [r for r in rows if shown[r.frame, names.index(r.marker)]]
    truth.write_visibility_csv(out / "visibility.csv", present)
    if recipe.hand and path.motions:
        _write_gripper_truth(recipe, path, out / "gripper.csv", T_ref_from_world)


def _write_timestamps(recipe: Recipe, cameras: list[Camera], recording: Path, n: int) -> None:
    """timestamps.csv beside a recording when the recipe asks for it (video.timestamps)."""
    if recipe.video.timestamps:
        truth.write_timestamps_csv(recording / "timestamps.csv", cameras, n, recipe.video.fps)


def _write_gripper_truth(
    recipe: Recipe, path: ObjectPath, out: Path, T_ref_from_world: np.ndarray
) -> None:
    """truth/<demo>/gripper.csv: the gripper-equivalent of the demonstrator's hand."""
    hand_poses, gaps_m = hand_path(path, recipe.video.fps, recipe.hand.approach_opening_m)
    hand = recipe.hand
    wrists = [
        hand_part_poses(T, gap, hand.geometry)["marker_wrist"][:3, 3]
        for T, gap in zip(hand_poses, gaps_m, strict=True)
    ]
    truth.write_gripper_csv(out, hand_poses, wrists, gaps_m - 2 * FINGER_RADIUS_M, T_ref_from_world)


def write_gripper_truth(recipe_path: Path, scene_dir: Path) -> None:
    """(Re)write truth/<demo>/gripper.csv of a scene rendered from `recipe_path`, without
    rendering anything."""
    recipe = load_recipe(recipe_path)
    client = p.connect(p.DIRECT)
    try:
        cell = build_cell(CellConfig.from_recipe(recipe), client)
        reference = cell.robots[recipe.calibration.reference_robot]
        T_ref_from_world = np.linalg.inv(reference.T_world_from_robot)
        cell.close()
    finally:
        p.disconnect(client)
    for index, demo in enumerate(recipe.demonstrations):
        path = _demo_plan(recipe, index)
        if recipe.hand and path.motions:
            out = Path(scene_dir) / "truth" / demo.name / "gripper.csv"
            _write_gripper_truth(recipe, path, out, T_ref_from_world)
