"""Both segmenters on the poses the pipeline reconstructs from the shipped scenes' videos (not
the truth poses), graded against truth/: the acceptance floors where they are met."""

from __future__ import annotations

import numpy as np
import pytest
from paths_synthetic import grade

from workbench.framework.plugins import PluginManager
from workbench.grading.truth import load_demo_truth
from workbench.io import read_json
from workbench.model import PosePath

NAMES = ("hough-plane", "velocity-breaks")
DEMOS = [
    ("push_pick_push", "demo"),
    ("push_pick_push_robot_error", "demo"),
    ("dual", "demo"),
    ("regrasp", "demo"),
    ("bundle", "demo1"),
    ("bundle", "demo2"),
    ("bundle", "demo3"),
]


def _graded(reconstructed, name: str, scene_name: str, demo: str):
    scene, run = reconstructed(scene_name)
    poses = PosePath.load(run.demo_path(demo, "poses.csv"))
    truth = load_demo_truth(scene.root, demo)
    table = np.array(read_json(scene.root / "truth" / "scene.json")["table_plane_ref"])
    segmenter = PluginManager.discover().get("segmenter", name).create()
    return grade(segmenter.segment(poses, scene.object.size_m), truth.labels, table)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(("scene_name", "demo"), DEMOS)
def test_reconstructed_poses_meet_the_floors(
    reconstructed, name: str, scene_name: str, demo: str
) -> None:
    result = _graded(reconstructed, name, scene_name, demo)
    assert result.meets_floors() and result.boundary_error_frames <= 3, result
    # published: 97.3-99.3% of frames right, slide planes within 0.46 degrees and 1.5 mm
    assert result.normal_error_deg <= 0.7, result
