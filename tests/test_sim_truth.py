"""The shipped synthetic scenes agree with their truth: marker blobs in the decoded videos sit
where the true P matrices project the true 3D markers; robot.csv, labels and poses agree."""

from __future__ import annotations

import csv
import json
import tomllib
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from workbench.simulation.camera import pixels_from_points
from workbench.simulation.video import read_frames

SAMPLE_DATA = Path(__file__).resolve().parent.parent / "sample_data"
SCENES = ["push_pick_push", "regrasp", "dual", "bundle", "push_pick_push_robot_error"]
WINDOW_PX = 9
FRAME_STRIDE = 2


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as stream:
        return list(csv.DictReader(stream))


@pytest.fixture(scope="module", params=SCENES)
def scene(request: pytest.FixtureRequest) -> Path:
    folder = SAMPLE_DATA / request.param
    if not (folder / "truth").is_dir():
        pytest.skip(f"{folder} not rendered")
    return folder


def _hue_sat(color: list[int]) -> tuple[int, int]:
    hsv = cv2.cvtColor(np.uint8([[color]]), cv2.COLOR_RGB2HSV)[0, 0]
    return int(hsv[0]), int(hsv[1])


def blob_centroid(hsv: np.ndarray, color: list[int], u: float, v: float) -> np.ndarray | None:
    """Centroid (u, v) of the marker-coloured blob nearest (u, v) in a small window, or None."""
    hue, _ = _hue_sat(color)
    c, r = round(u), round(v)
    r0, c0 = max(r - WINDOW_PX, 0), max(c - WINDOW_PX, 0)
    window = hsv[r0 : r + WINDOW_PX + 1, c0 : c + WINDOW_PX + 1].astype(int)
    hue_distance = np.minimum(np.abs(window[..., 0] - hue), 180 - np.abs(window[..., 0] - hue))
    mask = ((hue_distance <= 8) & (window[..., 1] >= 140) & (window[..., 2] >= 50)).astype(np.uint8)
    count, _, stats, centroids = cv2.connectedComponentsWithStats(mask)
    if count < 2:
        return None
    centres = centroids[1:] + np.array([c0, r0])
    nearest = np.argmin(np.linalg.norm(centres - [u, v], axis=1))
    return centres[nearest] if stats[nearest + 1, cv2.CC_STAT_AREA] >= 4 else None


def _blob_errors(
    video: Path, expected: dict[int, list[tuple[list[int], np.ndarray]]]
) -> tuple[np.ndarray, int]:
    """Pixel errors blob - expected over the frames of `expected`, and how many were not found."""
    errors, missing = [], 0
    for frame, rgb in enumerate(read_frames(video)):
        if frame not in expected:
            continue
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
        for color, uv in expected[frame]:
            found = blob_centroid(hsv, color, *uv)
            if found is None:
                missing += 1
            else:
                errors.append(np.linalg.norm(found - uv))
    return np.array(errors), missing


def _colors(scene: Path) -> dict[str, list[int]]:
    toml = tomllib.loads((scene / "scene.toml").read_text())
    colors = {m["name"]: m["color"] for m in toml["object"]["markers"]}
    colors |= {m["name"]: m["color"] for m in toml.get("hand", {}).get("markers", [])}
    return colors | {"marker": toml["calibration"]["marker"]["color"]}


def _cameras(scene: Path) -> dict[str, dict]:
    return json.loads((scene / "truth/cameras.json").read_text())["cameras"]


def _demos(scene: Path) -> list[str]:
    return sorted(p.name for p in (scene / "demonstrations").iterdir())


def test_demo_markers_project_onto_rendered_blobs(scene: Path) -> None:
    colors = _colors(scene)
    for demo in _demos(scene):
        visible = {
            (int(r["frame"]), r["camera"], r["marker"])
            for r in _rows(scene / f"truth/{demo}/visibility.csv")
            if r["visible"] == "1"
        }
        points = defaultdict(list)
        for r in _rows(scene / f"truth/{demo}/markers.csv"):
            points[int(r["frame"])].append((r["marker"], [float(r[k]) for k in "xyz"]))
        for camera, entry in _cameras(scene).items():
            P_ref = np.array(entry["P_ref"])
            expected = defaultdict(list)
            for frame in range(0, max(points) + 1, FRAME_STRIDE):
                for marker, xyz in points[frame]:
                    if (frame, camera, marker) in visible:
                        uv = pixels_from_points(P_ref, np.array(xyz))[0]
                        expected[frame].append((colors[marker], uv))
            errors, missing = _blob_errors(scene / f"demonstrations/{demo}/{camera}.mp4", expected)
            assert np.median(errors) <= 0.5, (demo, camera)
            assert missing <= 0.05 * (len(errors) + missing), (demo, camera)


def test_calibration_truth_projects_onto_the_hand_marker(scene: Path) -> None:
    color = _colors(scene)["marker"]
    for robot_dir in sorted((scene / "calibration").iterdir()):
        robot = robot_dir.name
        truth_dir = scene / f"truth/calibration/{robot}"
        rest = {int(r["frame"]): r for r in _rows(truth_dir / "markers.csv") if r["rest"] == "1"}
        visible = {
            (int(r["frame"]), r["camera"])
            for r in _rows(truth_dir / "visibility.csv")
            if r["visible"] == "1"
        }
        for camera, entry in _cameras(scene).items():
            P = np.array(entry["P_robot"][robot])
            expected = {
                f: [(color, pixels_from_points(P, np.array([float(r[k]) for k in "xyz"]))[0])]
                for f, r in rest.items()
                if (f, camera) in visible
            }
            assert len(expected) >= 0.9 * len(rest), (robot, camera)
            errors, missing = _blob_errors(robot_dir / f"{camera}.mp4", expected)
            assert np.median(errors) <= 0.5, (robot, camera)
            assert missing == 0, (robot, camera)


def test_robot_reports_forward_kinematics_with_the_injected_error(scene: Path) -> None:
    robots = json.loads((scene / "truth/robots.json").read_text())["robots"]
    for robot_dir in sorted((scene / "calibration").iterdir()):
        robot = robot_dir.name
        reported = {
            int(r["frame"]): [float(r[k]) for k in "xyz"] for r in _rows(robot_dir / "robot.csv")
        }
        true = {
            int(r["frame"]): [float(r[k]) for k in "xyz"]
            for r in _rows(scene / f"truth/calibration/{robot}/markers.csv")
            if r["rest"] == "1"
        }
        assert sorted(reported) == sorted(true)
        offsets_mm = 1000 * np.linalg.norm(
            np.array([reported[f] for f in true]) - np.array(list(true.values())), axis=1
        )
        if any(robots[robot]["joint_offsets_deg"]):
            assert offsets_mm.min() >= 3.0 and offsets_mm.max() <= 8.0
        else:
            assert offsets_mm.max() < 1e-3


def test_labels_and_poses_agree(scene: Path) -> None:
    toml = tomllib.loads((scene / "scene.toml").read_text())
    half_m = np.array(toml["object"]["size"]) / 2
    plane = np.array(json.loads((scene / "truth/scene.json").read_text())["table_plane_ref"])
    for demo in _demos(scene):
        poses = np.array(
            [[float(v) for v in r.values()] for r in _rows(scene / f"truth/{demo}/poses.csv")]
        )
        kinds = [r["kind"] for r in _rows(scene / f"truth/{demo}/labels.csv")]
        R = Rotation.from_quat(poses[:, 5:9])
        lowest_m = (
            poses[:, 2:5] @ plane[:3]
            + plane[3]
            - np.abs(R.as_matrix().transpose(0, 2, 1) @ plane[:3]) @ half_m
        )
        assert np.abs(lowest_m[[k != "unconstrained" for k in kinds]]).max() < 1e-5
        assert lowest_m.max() > 0.03
        step_m = np.linalg.norm(np.diff(poses[:, 2:5], axis=0), axis=1)
        turn = (R[1:] * R[:-1].inv()).as_rotvec()
        for f, kind in enumerate(kinds[1:], start=1):
            if kind == "rest" and kinds[f - 1] == "rest":
                assert step_m[f - 1] < 1e-9 and np.linalg.norm(turn[f - 1]) < 1e-9
            if kind == "constrained":
                assert np.linalg.norm(np.cross(turn[f - 1], plane[:3])) < 1e-6
        assert step_m.max() < 0.03, "no teleports"


def test_markers_follow_the_poses(scene: Path) -> None:
    toml = tomllib.loads((scene / "scene.toml").read_text())
    local = {m["name"]: np.array(m["position"]) for m in toml["object"]["markers"]}
    for demo in _demos(scene):
        poses = _rows(scene / f"truth/{demo}/poses.csv")
        for r in _rows(scene / f"truth/{demo}/markers.csv")[::7]:
            if r["marker"] not in local:
                continue
            pose = poses[int(r["frame"])]
            R = Rotation.from_quat([float(pose[k]) for k in ("qx", "qy", "qz", "qw")])
            expected = np.array([float(pose[k]) for k in "xyz"]) + R.apply(local[r["marker"]])
            assert np.allclose([float(r[k]) for k in "xyz"], expected, atol=1e-6)


def test_three_object_markers_visible_most_of_the_time(scene: Path) -> None:
    names = {
        m["name"] for m in tomllib.loads((scene / "scene.toml").read_text())["object"]["markers"]
    }
    for demo in _demos(scene):
        seen = defaultdict(int)
        for r in _rows(scene / f"truth/{demo}/visibility.csv"):
            seen[(int(r["frame"]), r["camera"])] += r["marker"] in names and r["visible"] == "1"
        assert np.mean([count >= 3 for count in seen.values()]) >= 0.7, demo


def test_sample_data_fits_in_55_mb() -> None:
    """The shipped scenes stay small enough to clone with the code (50.1 MB with wide_angle
    and uneven_light, whose noise and distortion cost mp4v more bytes per frame)."""
    if not all((SAMPLE_DATA / name / "truth").is_dir() for name in SCENES):
        pytest.skip("sample scenes not rendered")
    size = sum(f.stat().st_size for f in SAMPLE_DATA.rglob("*") if f.is_file())
    assert size <= 55e6
