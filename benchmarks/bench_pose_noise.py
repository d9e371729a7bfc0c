"""Pose noise benchmark: how far the reconstruction's carton pose is from the truth, frame by
frame, on the shipped scenes; the figures the replay's "vision" feedback sensing is given
(plugins/replay/sensing.py).

Per scene: the position and orientation error per axis (in the reference robot's frame, each
demonstration's mean removed: that bias is the calibration's, the same wherever the carton is
seen again), RMS and 95th percentile of their norms, the lag-1 autocorrelation of the errors
from one camera frame to the next, and the frames without a valid pose: over all frames, over
the frames where the demonstrator's hand hides an object marker from a camera (truth's
visibility.csv) and over the frames where the hand's tool point is near the carton's surface
(truth's gripper.csv). On push_pick_push_robot_error the rigid map between the robot's reported
frame and the true one (which the replay models itself) is fitted and removed first.

The reconstructions come from the test stage cache (tests/stage_cache.py): a cold cache runs
calibration, tracking and reconstruction first (a few seconds per scene).

    python benchmarks/bench_pose_noise.py [--scenes push_pick_push regrasp ...]
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np
from report_table import report
from scipy.spatial.transform import Rotation

from workbench.geometry import kabsch
from workbench.grading.truth import load_demo_truth, load_true_gripper
from workbench.model import PosePath
from workbench.scene import Scene, load_scene

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from stage_cache import PERCEPTION, StageCache  # noqa: E402

SCENES = ["push_pick_push", "regrasp", "dual", "bundle", "push_pick_push_robot_error"]
HIDDEN_FRACTION = 0.3  # a marker less than this much in view is hidden (workbench.grading.truth)
NEAR_M = (0.0, 0.02, 0.05, 0.10, np.inf)  # bins of the hand's distance from the carton's surface
HIDING_M = 0.02  # the hand this near the carton's surface may hide its markers (the first bin)
POOLED = SCENES[:4]  # the scenes without robot error: the figures the replay's sensing is given


def surface_distance_m(
    truth: PosePath, points_m: np.ndarray, half_size_m: np.ndarray
) -> np.ndarray:
    """Distance [F] of each frame's point from the surface of the box (0 inside)."""
    rotations = Rotation.from_quat(truth.quaternions_xyzw)
    local = rotations.inv().apply(points_m - truth.positions_m)
    outside = np.maximum(np.abs(local) - half_size_m, 0.0)
    return np.linalg.norm(outside, axis=1)


def pose_errors(poses: PosePath, truth: PosePath, remove_frame: bool) -> tuple[np.ndarray, ...]:
    """Position [F, 3] (m) and orientation (rotation vector, rad) [F, 3] errors of the valid
    frames, in the reference frame, after the rigid map onto the truth when `remove_frame`."""
    valid = poses.valid
    positions = poses.positions_m
    quaternions = np.where(valid[:, None], poses.quaternions_xyzw, [0.0, 0.0, 0.0, 1.0])
    rotations = Rotation.from_quat(quaternions)
    if remove_frame:
        rotation, translation = kabsch(positions[valid], truth.positions_m[valid])
        positions = positions @ rotation.T + translation
        rotations = Rotation.from_matrix(rotation) * rotations
    position = positions - truth.positions_m
    orientation = (rotations * Rotation.from_quat(truth.quaternions_xyzw).inv()).as_rotvec()
    return position, orientation


def lag_one(errors: np.ndarray, valid: np.ndarray) -> float:
    """Mean over axes of the correlation of the (mean-free) error with the next frame's."""
    pairs = valid[:-1] & valid[1:]
    centred = errors - errors[valid].mean(axis=0)
    now, after = centred[:-1][pairs], centred[1:][pairs]
    return float(np.mean(np.sum(now * after, axis=0) / np.sum(now * now, axis=0)))


def demo_figures(scene: Scene, poses: PosePath, demo: str) -> dict[str, np.ndarray]:
    """The per-frame figures of one demonstration, as arrays to pool over a scene."""
    truth = load_demo_truth(scene.root, demo)
    remove = scene.name.endswith("robot_error")
    position, orientation = pose_errors(poses, truth.poses, remove)
    valid = poses.valid
    rows = [truth.marker_names.index(marker.name) for marker in scene.object.markers]
    hidden = (truth.visible_fraction[:, rows] < HIDDEN_FRACTION).any(axis=(0, 1))
    gripper = load_true_gripper(scene.root, demo)
    tool = np.full((len(valid), 3), np.inf)
    tool[gripper.frames] = gripper.tool_m
    near = surface_distance_m(truth.poses, tool, 0.5 * np.asarray(scene.object.size_m))
    return {
        "position": position[valid] - position[valid].mean(axis=0),
        "orientation": orientation[valid] - orientation[valid].mean(axis=0),
        "bias_mm": np.array([1000 * np.linalg.norm(position[valid].mean(axis=0))]),
        "lag_position": np.array([lag_one(position, valid)]),
        "lag_orientation": np.array([lag_one(orientation, valid)]),
        "lost": ~valid,
        "lost_after_seen_near": ~valid[1:][valid[:-1] & (near[1:] < HIDING_M)],
        "lost_after_lost": ~valid[1:][~valid[:-1]],
        "hidden": hidden,
        "near_m": near,
    }


def scene_parts(name: str, cache: StageCache) -> list[dict[str, np.ndarray]]:
    """The per-frame figures of each demonstration of a scene."""
    scene = load_scene(ROOT / "sample_data" / name)
    run = cache.run(scene, PERCEPTION, {})
    return [
        demo_figures(scene, PosePath.load(run / demo / "poses.csv"), demo)
        for demo in scene.demonstrations
    ]


def pooled_figures(parts: list[dict[str, np.ndarray]]) -> dict[str, float]:
    """The pose noise figures of demonstrations, pooled."""
    pooled = {key: np.concatenate([part[key] for part in parts]) for key in parts[0]}
    position_mm = 1000 * pooled["position"]
    orientation_deg = np.degrees(pooled["orientation"])
    figures = {
        "frames": len(pooled["lost"]),
        "bias_mm_max": float(pooled["bias_mm"].max()),
        **_axes("position_sd_mm", position_mm),
        "position_rms_mm": _rms(position_mm),
        "position_p95_mm": float(np.percentile(np.linalg.norm(position_mm, axis=1), 95)),
        **_axes("orientation_sd_deg", orientation_deg),
        "orientation_rms_deg": _rms(orientation_deg),
        "orientation_p95_deg": float(np.percentile(np.linalg.norm(orientation_deg, axis=1), 95)),
        "lag1_position": float(pooled["lag_position"].mean()),
        "lag1_orientation": float(pooled["lag_orientation"].mean()),
        "lost_frames": int(pooled["lost"].sum()),
        "lost_when_hidden": _share(pooled["lost"], pooled["hidden"]),
        "lost_when_clear": _share(pooled["lost"], ~pooled["hidden"]),
        "hidden_frames": int(pooled["hidden"].sum()),
        "lost_after_seen_near": _share(pooled["lost_after_seen_near"]),
        "lost_after_lost": _share(pooled["lost_after_lost"]),
    }
    for low, high in itertools.pairwise(NEAR_M):
        inside = (pooled["near_m"] >= low) & (pooled["near_m"] < high)
        figures[f"lost_hand_{100 * low:.0f}_{100 * high:.0f}cm"] = _share(pooled["lost"], inside)
        figures[f"frames_hand_{100 * low:.0f}_{100 * high:.0f}cm"] = int(inside.sum())
    return figures


def _axes(name: str, errors: np.ndarray) -> dict[str, float]:
    return {f"{name}_{axis}": float(sd) for axis, sd in zip("xyz", errors.std(axis=0), strict=True)}


def _rms(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(errors**2, axis=1))))


def _share(flags: np.ndarray, among: np.ndarray | None = None) -> float:
    chosen = flags if among is None else flags[among]
    return float(chosen.mean()) if len(chosen) else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", default=SCENES)
    arguments = parser.parse_args()
    cache = StageCache()
    parts = {name: scene_parts(name, cache) for name in arguments.scenes}
    pooled = [part for name in POOLED if name in parts for part in parts[name]]
    for name, figures in [
        *((name, pooled_figures(demos)) for name, demos in parts.items()),
        ("pooled", pooled_figures(pooled)),
    ]:
        lines = [f"{name}:"] + [f"  {key:28} {value:.4g}" for key, value in figures.items()]
        report(f"pose_noise/{name}", figures, *lines)


if __name__ == "__main__":
    main()
