"""A synthetic scene drawn without a renderer: marker discs at the true projections.

Two known cameras watch robots whose hand markers rest at grid points, and a box whose four
markers follow a known path. Centroids of the drawn discs are the true pixels to a small
fraction of a pixel, so calibration and reconstruction can be graded exactly.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import tomli_w
from cameras import EYES_M, projection_matrix
from scenes import SETTINGS
from scipy.spatial.transform import Rotation

from workbench.geometry import transform_from_rotation_translation, transform_points
from workbench.vision import dlt

SIZE_PX = (640, 416)
FOCAL_PX = 520.0
RADIUS_PX = 5.0
MAGENTA = (255, 0, 255)
BACKGROUND = (205, 190, 170)
OBJECT = {  # a larger box than the sample scenes', so its markers stay apart at this resolution
    "shape": "box",
    "size": [0.12, 0.12, 0.12],
    "mass": 0.3,
    "markers": [
        {"name": "red", "color": [230, 40, 40], "position": [0.0, 0.0, 0.06]},
        {"name": "green", "color": [40, 200, 60], "position": [0.06, 0.03, 0.0]},
        {"name": "blue", "color": [40, 80, 230], "position": [-0.06, -0.03, 0.0]},
        {"name": "yellow", "color": [240, 220, 40], "position": [0.0, 0.06, 0.02]},
    ],
}
T_REF_FROM_RIGHT = transform_from_rotation_translation(
    Rotation.from_euler("z", 178.0, degrees=True).as_matrix(), [0.95, 0.05, 0.002]
)


@dataclass
class SyntheticScene:
    """What was drawn: cameras' true DLTs, robot transforms, the object's true poses."""

    root: Path
    dlts: np.ndarray
    transforms: dict[str, np.ndarray]
    positions_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    rotations: Rotation | None = None
    hidden: dict[tuple[str, int], set[str]] = field(default_factory=dict)


def true_dlts() -> np.ndarray:
    return np.stack(
        [
            dlt.dlt_from_matrix(projection_matrix(eye, focal_px=FOCAL_PX, size_px=SIZE_PX))
            for eye in EYES_M[:2]
        ]
    )


def draw(pixels: dict[tuple[int, int, int], list[np.ndarray]], seed: int) -> np.ndarray:
    """A frame with a disc of each colour at each pixel, on a noisy background."""
    width, height = SIZE_PX
    image = np.empty((height, width, 3), np.uint8)
    image[:] = BACKGROUND
    for colour, centres in pixels.items():
        for centre in centres:
            if np.all(np.isfinite(centre)):
                point = tuple(round(c * 16) for c in centre)
                cv2.circle(image, point, round(RADIUS_PX * 16), colour, -1, cv2.LINE_AA, 4)
    return np.clip(image + _noise(seed % 5), 0, 255).astype(np.uint8)


@functools.cache
def _noise(seed: int) -> np.ndarray:
    """One of a few fixed pixel-noise images (sigma 1.5 grey levels)."""
    width, height = SIZE_PX
    return np.random.default_rng(seed).normal(0, 1.5, (height, width, 3)).astype(np.float32)


def write_video(folder: Path, frames: list[np.ndarray]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for index, frame in enumerate(frames):
        image = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
        cv2.imwrite(str(folder / f"{index:04d}.png"), image, [cv2.IMWRITE_PNG_COMPRESSION, 1])


def grid_in_robot_frame(n: int = 3) -> np.ndarray:
    axis = np.linspace(-0.12, 0.12, n)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    return grid + np.array([0.45, 0.0, 0.2])


def write_calibration(
    scene: SyntheticScene,
    robot: str,
    grid: np.ndarray,
    rest: int = 2,
    static_marker_m: np.ndarray | None = None,
) -> None:
    """Rest `rest` frames at each grid point, one moving frame between points."""
    folder = scene.root / "calibration" / robot
    in_reference = transform_points(scene.transforms[robot], grid)
    lines, sequences = ["frame,x,y,z"], {camera: [] for camera in ("cam0", "cam1")}
    frame = 0
    for point, reported in zip(in_reference, grid, strict=True):
        for step in range(rest + 1):  # the last frame of each point stands for the move
            for index, camera in enumerate(sequences):
                centres = [dlt.pixels_from_points(scene.dlts[index], point)]
                if static_marker_m is not None:
                    centres.append(dlt.pixels_from_points(scene.dlts[index], static_marker_m))
                sequences[camera].append(draw({MAGENTA: centres}, seed=frame * 7 + index))
            if step < rest:
                lines.append(",".join(str(value) for value in [frame, *map(float, reported)]))
            frame += 1
    for camera, frames in sequences.items():
        write_video(folder / camera, frames)
    (folder / "robot.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")


def object_path(frames: int) -> tuple[np.ndarray, Rotation]:
    """Slide then lift and turn: positions [F, 3] (m) and rotations of the box."""
    t = np.linspace(0.0, 1.0, frames)
    positions = np.stack(
        [0.35 + 0.2 * t, -0.1 + 0.15 * t, 0.04 + 0.1 * np.clip(2 * t - 1, 0, 1)], -1
    )
    rotations = Rotation.from_euler(
        "zx", np.stack([40 * t, 25 * np.clip(2 * t - 1, 0, 1)], -1), degrees=True
    )
    return positions, rotations


def write_demo(
    scene: SyntheticScene, frames: int = 30, hidden: dict[tuple[str, int], set[str]] | None = None
) -> None:
    """The box moving with its markers drawn; `hidden[(camera, frame)]` names markers not drawn."""
    markers = OBJECT["markers"]
    layout = np.array([marker["position"] for marker in markers])
    positions, rotations = object_path(frames)
    scene.positions_m, scene.rotations, scene.hidden = positions, rotations, hidden or {}
    for index, camera in enumerate(("cam0", "cam1")):
        sequence = []
        for frame in range(frames):
            world = rotations[frame].apply(layout) + positions[frame]
            drawn = {}
            for marker, point in zip(markers, world, strict=True):
                if marker["name"] not in scene.hidden.get((camera, frame), set()):
                    pixel = dlt.pixels_from_points(scene.dlts[index], point)
                    drawn.setdefault(tuple(marker["color"]), []).append(pixel)
            sequence.append(draw(drawn, seed=1000 + frame * 3 + index))
        write_video(scene.root / "demonstrations" / "demo1" / camera, sequence)


def write_synthetic_scene(
    root: Path,
    robots: tuple[str, ...] = ("left",),
    hidden: dict[tuple[str, int], set[str]] | None = None,
) -> SyntheticScene:
    """A complete scene folder; with robots ("left", "right") the second stands opposite."""
    transforms = {"left": np.eye(4), "right": T_REF_FROM_RIGHT}
    scene = SyntheticScene(root, true_dlts(), {robot: transforms[robot] for robot in robots})
    settings = {key: value for key, value in SETTINGS.items() if key not in ("hand", "cell")}
    settings["object"] = OBJECT
    settings["robots"] = [{"name": robot, "urdf": "franka_panda/panda.urdf"} for robot in robots]
    root.mkdir(parents=True, exist_ok=True)
    (root / "scene.toml").write_text(tomli_w.dumps(settings), encoding="utf-8")
    grid = grid_in_robot_frame()
    write_calibration(scene, "left", grid)
    if "right" in robots:
        write_calibration(scene, "right", grid, static_marker_m=np.array([0.45, 0.12, 0.32]))
    write_demo(scene, hidden=hidden)
    return scene
