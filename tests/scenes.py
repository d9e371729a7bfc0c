"""A tiny but complete scene folder for tests: PNG-frame videos, robot.csv, scene.toml."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import tomli_w

CAMERAS = ("cam0", "cam1")
IMAGE_SIZE_PX = (32, 24)  # width, height
CALIBRATION_FRAMES = 4
DEMO_FRAMES = 5

SETTINGS: dict[str, Any] = {
    "name": "tiny",
    "cameras": {"names": list(CAMERAS), "fps": 15.0},
    "calibration": {"reference_robot": "left", "marker": {"color": [255, 0, 255]}},
    "object": {
        "shape": "box",
        "size": [0.05, 0.06, 0.05],
        "mass": 0.2,
        "markers": [
            {"name": "red", "color": [230, 40, 40], "position": [0.0, 0.0, 0.025]},
            {"name": "green", "color": [40, 200, 60], "position": [0.025, 0.015, 0.0]},
            {"name": "blue", "color": [40, 80, 230], "position": [-0.025, -0.015, 0.0]},
            {"name": "yellow", "color": [240, 220, 40], "position": [0.0, 0.03, 0.01]},
        ],
    },
    "hand": {"markers": [{"name": "wrist", "color": [250, 140, 30]}]},
    "robots": [{"name": "left", "urdf": "franka_panda/panda.urdf"}],
    "cell": {
        "table": {"height": 0.625, "size": [1.5, 1.0]},
        "robots": {"left": {"base_position": [0.0, 0.0, 0.625], "base_rpy": [0.0, 0.0, 0.0]}},
    },
}


def write_frames(folder: Path, count: int, seed: int = 0) -> None:
    """A folder of `count` small PNG frames named by index."""
    folder.mkdir(parents=True, exist_ok=True)
    generator = np.random.default_rng(seed)
    width, height = IMAGE_SIZE_PX
    for index in range(count):
        image = generator.integers(0, 255, (height, width, 3), dtype=np.uint8)
        cv2.imwrite(str(folder / f"{index:06d}.png"), image)


def write_scene(root: Path, settings: dict[str, Any] | None = None) -> Path:
    """Write the tiny scene (or one with other settings) to `root`; returns `root`."""
    root.mkdir(parents=True, exist_ok=True)
    settings = copy.deepcopy(SETTINGS if settings is None else settings)
    (root / "scene.toml").write_text(tomli_w.dumps(settings), encoding="utf-8")
    calibration = root / "calibration" / "left"
    for camera in CAMERAS:
        write_frames(calibration / camera, CALIBRATION_FRAMES)
        write_frames(root / "demonstrations" / "demo1" / camera, DEMO_FRAMES)
    (calibration / "robot.csv").write_text(
        "frame,x,y,z\n1,0.4,0.0,0.2\n3,0.5,0.1,0.25\n", encoding="utf-8"
    )
    return root
