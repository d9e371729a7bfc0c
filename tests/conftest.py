"""Shared fixtures: a tiny valid scene folder, and the shipped scenes taken through the stages
once, from the content-addressed cache of stage outputs (tests/stage_cache.py) shared by every
test and every session."""

from __future__ import annotations

import inspect
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from scenes import write_scene
from stage_cache import PERCEPTION, StageCache

from workbench.framework.runfolder import RunFolder
from workbench.scene import Scene, load_scene

SAMPLE_DATA = Path(__file__).parents[1] / "sample_data"


@pytest.fixture
def scene_dir(tmp_path: Path) -> Path:
    """A fresh copy of the tiny scene."""
    return write_scene(tmp_path / "scene")


@pytest.fixture(scope="session")
def staged(
    tmp_path_factory: pytest.TempPathFactory,
) -> Callable[..., tuple[Scene, RunFolder]]:
    """A shipped scene (by name) taken through `stages` with `choices` (stage: name): this
    session's copy of the cache entry, made once per session however many tests ask for it."""
    cache, scenes = StageCache(), {}
    done: dict[tuple, tuple[Scene, RunFolder]] = {}

    def run(name: str, stages: tuple[str, ...], **choices: str) -> tuple[Scene, RunFolder]:
        key = (name, stages, *sorted(choices.items()))
        if key not in done:
            scene = scenes.setdefault(name, load_scene(SAMPLE_DATA / name))
            root = tmp_path_factory.mktemp(name) / "run"
            shutil.copytree(cache.run(scene, stages, choices), root)
            done[key] = scene, RunFolder(root)
        return done[key]

    return run


@pytest.fixture(scope="session")
def reconstructed(
    staged: Callable[..., tuple[Scene, RunFolder]],
) -> Callable[[str], tuple[Scene, RunFolder]]:
    """A shipped scene (by name) run through calibration, tracking and reconstruction."""
    return lambda name: staged(name, PERCEPTION)


@pytest.fixture(scope="session")
def run_dir(staged: Callable[..., tuple[Scene, RunFolder]]) -> Path:
    """A run of every perception stage on push_pick_push (reconstructed, segmented and
    bundled)."""
    return staged("push_pick_push", (*PERCEPTION, "segmenter", "bundle_selector"))[1].root


@pytest.fixture(scope="session")
def replayed(
    staged: Callable[..., tuple[Scene, RunFolder]],
) -> Callable[..., tuple[Scene, RunFolder]]:
    """A shipped scene (by name) taken through every stage, once per choice of implementations
    (stage=name keywords; with a bundle selector chosen, the bundle stage runs too)."""

    def run(name: str, **implementations: str) -> tuple[Scene, RunFolder]:
        bundled = ("bundle_selector",) if "bundle_selector" in implementations else ()
        stages = (*PERCEPTION, "segmenter", *bundled, "planner", "executor")
        return staged(name, stages, **implementations)

    return run


def pytest_configure(config: pytest.Config) -> None:
    """Declare the `xdist_group` mark, also where pytest-xdist is not installed."""
    config.addinivalue_line("markers", "xdist_group(name): run on one pytest-xdist worker")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """With `-n 2` (pytest-xdist), the tests that export a notebook run on one worker:
    `marimo export` writes its session snapshot beside the notebooks, where those tests remove
    it again."""
    for item in items:
        function = getattr(item, "function", None)
        exports = function is not None and '"export"' in inspect.getsource(function)
        if exports or "no_session_snapshot" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("marimo-export"))


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config: pytest.Config, log: object) -> object:
    """Under pytest-xdist, tests of one `xdist_group` go to one worker (`--dist loadgroup`),
    the others to whichever worker is free."""
    from xdist.scheduler import LoadGroupScheduling

    return LoadGroupScheduling(config, log)
