"""Ground truth of synthetic scenes (`truth/`), and grading a run against it.

Only tests, benchmarks and reports read this: no perception or planning stage does. The
files are those `workbench simulate` writes (docs/simulation.md).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.errors import DataFileError
from workbench.geometry import rotation_angle_deg
from workbench.io import read_json
from workbench.model import MarkerPath, PixelTracks, PosePath
from workbench.robotics.hand import GripperPath

WHOLE_FRACTION = 0.8  # a marker this much in view has reappeared (its centroid is right)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as stream:
        return list(csv.DictReader(stream))


@dataclass(frozen=True)
class DemoTruth:
    """True poses, labels, marker positions and per-camera pixels of one demonstration.

    Only poses.csv is required: without labels.csv `labels` is None, without markers.csv
    `markers_m` is None, without visibility.csv `camera_names`, `pixels_px`, `visible` and
    `visible_fraction` are None. `marker_names` come from markers.csv, else visibility.csv.
    """

    poses: PosePath
    labels: list[str] | None
    marker_names: list[str]
    markers_m: np.ndarray | None  # [F, M, 3]
    camera_names: list[str] | None
    pixels_px: np.ndarray | None  # [C, M, F, 2]
    visible: np.ndarray | None  # [C, M, F]
    visible_fraction: np.ndarray | None  # [C, M, F]: share of the unoccluded disc in view


def load_true_gripper(scene_root: Path, demo: str) -> GripperPath | None:
    """The true gripper-equivalent of the demonstrator's hand, one entry per row of
    truth/<demo>/gripper.csv (its `frames`); None when the scene has no such file."""
    path = Path(scene_root) / "truth" / demo / "gripper.csv"
    if not path.is_file():
        return None
    rows = _rows(path)
    columns = ("x", "y", "z", "ax", "ay", "az", "cx", "cy", "cz", "opening")
    values = np.array([[float(row[key]) for key in columns] for row in rows]).reshape(-1, 10)
    count = len(values)
    return GripperPath(
        np.array([int(row["frame"]) for row in rows], dtype=int),
        values[:, 0:3],
        values[:, 3:6],
        values[:, 6:9],
        values[:, 9],
        np.ones(count, bool),
        np.zeros(count, bool),
    )


def _optional_rows(path: Path) -> list[dict[str, str]] | None:
    """The rows of a CSV file, or None when there is no such file."""
    return _rows(path) if path.is_file() else None


POSE_COLUMNS = ("t", "x", "y", "z", "qx", "qy", "qz", "qw")


def true_poses_path(scene_root: Path, demo: str) -> Path:
    """truth/<demo>/poses.csv of a scene (it may not exist)."""
    return Path(scene_root) / "truth" / demo / "poses.csv"


def load_true_poses(scene_root: Path, demo: str) -> PosePath | None:
    """The demonstration's true poses (every frame valid); None when the scene has none."""
    path = true_poses_path(scene_root, demo)
    if not path.is_file():
        return None
    with path.open(encoding="utf-8") as stream:
        rows = list(csv.DictReader(stream))
    try:
        frames = np.array([int(row["frame"]) for row in rows])
        values = np.array([[float(row[key]) for key in POSE_COLUMNS] for row in rows])
    except (KeyError, TypeError, ValueError) as error:
        raise DataFileError(
            f"{path}: expected the columns frame,{','.join(POSE_COLUMNS)} ({error!r})"
        ) from None
    values = values.reshape(-1, len(POSE_COLUMNS))
    return PosePath(frames, values[:, 0], values[:, 1:4], values[:, 4:8], np.ones(len(rows), bool))


def _true_markers(rows: list[dict[str, str]], names: list[str], frames: int) -> np.ndarray:
    markers = np.full((frames, len(names), 3), np.nan)
    for row in rows:
        markers[int(row["frame"]), names.index(row["marker"])] = [float(row[k]) for k in "xyz"]
    return markers


def _true_views(
    rows: list[dict[str, str]], names: list[str], frames: int
) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """Cameras, pixels [C, M, F, 2], visible [C, M, F] and in-view fraction of visibility.csv."""
    cameras = list(dict.fromkeys(row["camera"] for row in rows))
    pixels = np.full((len(cameras), len(names), frames, 2), np.nan)
    visible = np.zeros((len(cameras), len(names), frames), bool)
    fraction = np.zeros(visible.shape)
    for row in rows:
        where = (cameras.index(row["camera"]), names.index(row["marker"]), int(row["frame"]))
        pixels[where] = float(row["u"]), float(row["v"])
        visible[where] = row["visible"] == "1"
        fraction[where] = float(row["fraction"])
    return cameras, pixels, visible, fraction


def load_demo_truth(scene_root: Path, demo: str) -> DemoTruth:
    """Read truth/<demo>/: poses.csv, and labels.csv, markers.csv, visibility.csv where
    present (see DemoTruth)."""
    folder = Path(scene_root) / "truth" / demo
    poses = load_true_poses(scene_root, demo)
    if poses is None:
        raise FileNotFoundError(f"{true_poses_path(scene_root, demo)}: not found")
    frames = len(poses.frames)
    label_rows = _optional_rows(folder / "labels.csv")
    marker_rows = _optional_rows(folder / "markers.csv")
    view_rows = _optional_rows(folder / "visibility.csv")
    named = marker_rows if marker_rows is not None else view_rows or []
    names = list(dict.fromkeys(row["marker"] for row in named))
    views = (None,) * 4 if view_rows is None else _true_views(view_rows, names, frames)
    return DemoTruth(
        poses,
        None if label_rows is None else [row["kind"] for row in label_rows],
        names,
        None if marker_rows is None else _true_markers(marker_rows, names, frames),
        *views,
    )


def true_robot_transforms(scene_root: Path) -> dict[str, np.ndarray]:
    """T_ref_from_robot of every robot, from truth/robots.json."""
    robots = read_json(Path(scene_root) / "truth" / "robots.json")["robots"]
    return {name: np.array(entry["T_ref_from_robot"]) for name, entry in robots.items()}


def reacquisition_delays(
    tracked_visible: np.ndarray, fraction: np.ndarray, whole: float = WHOLE_FRACTION
) -> list[int]:
    """For one marker in one camera ([F] each): after every occlusion, the frames from its
    reappearance (the first frame at least `whole` of it is in view, before it hides again) to
    the tracker seeing it again."""
    hidden = fraction < 0.3
    delays = []
    for end in np.flatnonzero(hidden[:-1] & ~hidden[1:]) + 1:
        run_end = end + (np.argmax(hidden[end:]) if hidden[end:].any() else len(hidden) - end)
        whole_frames = np.flatnonzero(fraction[end:run_end] >= whole)
        if len(whole_frames):
            seen = np.flatnonzero(tracked_visible[end:run_end])
            first_seen = seen[0] if len(seen) else run_end - end
            delays.append(int(max(first_seen - whole_frames[0], 0)))
    return delays


def tracking_errors(tracks: PixelTracks, truth: DemoTruth) -> dict[str, float]:
    """Pixel error of detected markers, occlusions the tracker failed to flag, and the
    longest delay in frames to re-acquire a marker after it reappears whole."""
    if truth.pixels_px is None:
        raise ValueError("the truth has no visibility.csv: tracking cannot be graded")
    rows = [truth.marker_names.index(name) for name in tracks.marker_names]
    cams = [truth.camera_names.index(name) for name in tracks.camera_names]
    true_pixels = truth.pixels_px[cams][:, rows]
    true_visible = truth.visible[cams][:, rows]
    fraction = truth.visible_fraction[cams][:, rows]
    both = tracks.visible & true_visible
    errors = np.linalg.norm(tracks.pixels_px - true_pixels, axis=-1)[both]
    delays = [
        delay
        for camera in range(len(cams))
        for marker in range(len(rows))
        for delay in reacquisition_delays(tracks.visible[camera, marker], fraction[camera, marker])
    ]
    return {
        "median_px": float(np.median(errors)),
        "p95_px": float(np.percentile(errors, 95)),
        "max_px": float(errors.max()),
        "unflagged_occlusions": int((tracks.visible & ~true_visible).sum()),
        "missed_visible_fraction": float(
            (~tracks.visible & true_visible).sum() / true_visible.sum()
        ),
        "reappearances": len(delays),
        "max_reacquisition_frames": max(delays, default=0),
    }


def gripper_errors(
    found: GripperPath, frames: np.ndarray, true: GripperPath, rows: np.ndarray
) -> dict[str, float]:
    """RMS error of a gripper-equivalent path's `frames` against the true one's `rows` (the
    same frames): tool point, approach axis, opening."""
    tool_mm = 1000 * np.linalg.norm(found.tool_m[frames] - true.tool_m[rows], axis=1)
    cosine = np.clip(np.sum(found.approach[frames] * true.approach[rows], axis=1), -1.0, 1.0)
    opening_mm = 1000 * (found.opening_m[frames] - true.opening_m[rows])
    return {
        "tool_rms_mm": float(np.sqrt(np.mean(tool_mm**2))),
        "approach_rms_deg": float(np.sqrt(np.mean(np.degrees(np.arccos(cosine)) ** 2))),
        "opening_rms_mm": float(np.sqrt(np.mean(opening_mm**2))),
    }


def reconstruction_errors(
    markers: MarkerPath, poses: PosePath, truth: DemoTruth
) -> dict[str, float]:
    """RMS marker error (triangulated points), object position and orientation error."""
    if truth.markers_m is None:
        raise ValueError("the truth has no markers.csv: the reconstruction cannot be graded")
    rows = [truth.marker_names.index(name) for name in markers.marker_names]
    marker_errors = np.linalg.norm(markers.positions_m - truth.markers_m[:, rows], axis=-1)[
        markers.valid
    ]
    valid = poses.valid
    position_errors = np.linalg.norm(
        poses.positions_m[valid] - truth.poses.positions_m[valid], axis=-1
    )
    angle_errors = rotation_angle_deg(
        Rotation.from_quat(poses.quaternions_xyzw[valid]).as_matrix(),
        Rotation.from_quat(truth.poses.quaternions_xyzw[valid]).as_matrix(),
    )
    return {
        "marker_rms_mm": 1000 * float(np.sqrt(np.mean(marker_errors**2))),
        "position_rms_mm": 1000 * float(np.sqrt(np.mean(position_errors**2))),
        "orientation_rms_deg": float(np.sqrt(np.mean(angle_errors**2))),
        "valid_pose_fraction": float(valid.mean()),
    }
