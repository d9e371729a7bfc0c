"""Shared fixtures: a tiny valid scene folder, and the shipped scenes reconstructed once."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from scenes import write_scene

from workbench.framework.pipeline import Pipeline, StageChoice
from workbench.framework.plugins import PluginManager
from workbench.framework.runfolder import RunFolder
from workbench.scene import Scene, load_scene

SAMPLE_DATA = Path(__file__).parents[1] / "sample_data"


@pytest.fixture
def scene_dir(tmp_path: Path) -> Path:
    """A fresh copy of the tiny scene."""
    return write_scene(tmp_path / "scene")


@pytest.fixture(scope="session")
def reconstructed(
    tmp_path_factory: pytest.TempPathFactory,
) -> Callable[[str], tuple[Scene, RunFolder]]:
    """A shipped scene (by name) run through calibration, tracking and reconstruction, once
    per session however many tests ask for it."""
    done: dict[str, tuple[Scene, RunFolder]] = {}

    def run(name: str) -> tuple[Scene, RunFolder]:
        if name not in done:
            scene = load_scene(SAMPLE_DATA / name)
            folder = RunFolder(tmp_path_factory.mktemp(name))
            folder.start(scene.root)
            pipeline = Pipeline(PluginManager.discover())
            for stage in ("calibrator", "tracker", "reconstructor"):
                pipeline.run_stage(stage, scene, folder)
            done[name] = scene, folder
        return done[name]

    return run


@pytest.fixture(scope="session")
def run_dir(
    reconstructed: Callable[[str], tuple[Scene, RunFolder]],
    tmp_path_factory: pytest.TempPathFactory,
) -> Path:
    """A run of every perception stage on push_pick_push (a copy of the reconstructed run,
    segmented and bundled), made once per session."""
    scene, source = reconstructed("push_pick_push")
    root = tmp_path_factory.mktemp("perception-run") / "run"
    shutil.copytree(source.root, root)
    pipeline = Pipeline(PluginManager.discover())
    for stage in ("segmenter", "bundle_selector"):
        pipeline.run_stage(stage, scene, RunFolder(root))
    return root


@pytest.fixture(scope="session")
def replayed(
    reconstructed: Callable[[str], tuple[Scene, RunFolder]],
    tmp_path_factory: pytest.TempPathFactory,
) -> Callable[..., tuple[Scene, RunFolder]]:
    """A shipped scene (by name) taken through every stage, the reconstruction shared with
    `reconstructed`, once per session and choice of implementations (stage=name keywords;
    with a bundle selector chosen, the bundle stage runs too)."""
    done: dict[tuple, tuple[Scene, RunFolder]] = {}

    def run(name: str, **implementations: str) -> tuple[Scene, RunFolder]:
        key = (name, *sorted(implementations.items()))
        if key not in done:
            scene, source = reconstructed(name)
            root = tmp_path_factory.mktemp(f"{name}-replayed") / "run"
            shutil.copytree(source.root, root)
            choices = {stage: StageChoice(chosen) for stage, chosen in implementations.items()}
            pipeline = Pipeline(PluginManager.discover(), choices)
            bundled = ["bundle_selector"] if "bundle_selector" in implementations else []
            for stage in ["segmenter", *bundled, "planner", "executor"]:
                pipeline.run_stage(stage, scene, RunFolder(root))
            done[key] = scene, RunFolder(root)
        return done[key]

    return run
