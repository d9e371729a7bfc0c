"""Run folders for the notebooks and the report: loading one into a `RunView`, making a
default run, and the notebooks' cache of stage runs keyed by their inputs."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from zipfile import BadZipFile

import numpy as np

from workbench.errors import WorkbenchError
from workbench.framework.pipeline import Pipeline, StageChoice
from workbench.framework.plugins import PluginManager
from workbench.framework.runfolder import RunFolder
from workbench.framework.stages import Progress, no_progress
from workbench.framework.table import DEMO, ENTRIES, ROBOT, STAGES
from workbench.io import read_npz, write_json
from workbench.model import (
    Calibration,
    MarkerPath,
    PixelTracks,
    Plan,
    PosePath,
    ReplayResult,
    Segmentation,
    Segmentations,
    TrajectoryBundle,
)
from workbench.robotics.hand import HAND_MARKERS
from workbench.scene import Scene, load_scene
from workbench.scene.samples import sample_data_dir

REPLAY_FRAMES_FILE = "replay_frames.npz"


def sample_scenes(*near: Path | None) -> dict[str, Path]:
    """The shipped scenes, by folder name (`sample_data_dir(*near)`)."""
    samples = sample_data_dir(*near)
    found = [] if samples is None else sorted(samples.glob("*/scene.toml"))
    return {path.parent.name: path.parent for path in found}


def cli_path(value: Any) -> Path | None:
    """A path given on the command line (`mo.cli_args()`), or None when not given."""
    if value is None or value == "" or isinstance(value, bool):
        return None
    return Path(str(value)).expanduser()


@dataclass(frozen=True)
class ReplayFrames:
    """Rendered snapshots of a replay: `frames` [K, H, W, 3] RGB at `times_s` [K]."""

    times_s: np.ndarray
    frames: np.ndarray


@dataclass
class RunView:
    """Whatever a run folder holds, loaded with the model classes. A file is absent when the
    run has none; `problems` says, by path relative to the run folder, which files of the
    stages run.json records are missing or cannot be read (those are absent too)."""

    root: Path
    record: dict[str, Any]
    scene: Scene | None
    scene_problem: str = ""
    calibration: Calibration | None = None
    tracks: dict[str, PixelTracks] = field(default_factory=dict)
    markers: dict[str, MarkerPath] = field(default_factory=dict)
    poses: dict[str, PosePath] = field(default_factory=dict)
    segmentations: dict[str, Segmentation] = field(default_factory=dict)
    bundle: TrajectoryBundle | None = None
    plans: dict[str, Plan] = field(default_factory=dict)
    replays: dict[str, ReplayResult] = field(default_factory=dict)
    replay_frames: dict[str, ReplayFrames] = field(default_factory=dict)
    problems: dict[str, str] = field(default_factory=dict)

    @property
    def demos(self) -> list[str]:
        found = set(self.tracks) | set(self.poses) | set(self.segmentations) | set(self.plans)
        if self.scene is not None:
            return [demo for demo in self.scene.demonstrations if demo in found] or sorted(found)
        return sorted(found)

    def stage_problems(self, stage: str) -> dict[str, str]:
        """The problems of the files `stage` writes, by relative path."""
        names = {name.rpartition("/")[2] for name in ENTRIES[stage].writes}
        return {path: text for path, text in self.problems.items() if Path(path).name in names}


UNREADABLE = (WorkbenchError, OSError, ValueError, KeyError, TypeError, EOFError, BadZipFile)
"""What loading a damaged stage file raises (a truncated .npz: BadZipFile or EOFError)."""


def load_run(root: Path) -> RunView:
    """Load a run folder; raises WorkbenchError when it has no run.json or an unreadable one.
    A stage file that is missing or cannot be read is a problem of the view, not an error."""
    run = RunFolder(Path(root))
    if not run.record_path.is_file():
        raise WorkbenchError(f"{run.root}: not a run folder (no run.json)")
    scene, problem = None, ""
    try:
        scene = load_scene(run.scene_root())
    except WorkbenchError as error:
        problem = str(error)
    view = RunView(run.root, run.read_record(), scene, problem)
    view.calibration = _read(view, run.calibration_path, Calibration.load)
    for folder in sorted(path for path in run.root.iterdir() if path.is_dir()):
        _load_demo(view, run, folder.name)
    view.segmentations = _read(view, run.segments_path, Segmentations.load) or {}
    view.bundle = _read(view, run.bundle_path, TrajectoryBundle.load)
    demos = list(scene.demonstrations) if scene is not None else view.demos
    for path, stage in expected_files(view.record, demos).items():
        if not (run.root / path).is_file() and path not in view.problems:
            view.problems[path] = f"missing (run.json records the {stage} stage, which writes it)"
    return view


def expected_files(record: Mapping[str, Any], demos: Iterable[str]) -> dict[str, str]:
    """The files the stages that `record` (run.json) records write, by path relative to the
    run folder ("<demo>/" names once per demonstration), each with its stage."""
    expected = {}
    for stage in record.get("stages", {}):
        for name in ENTRIES[stage].writes if stage in ENTRIES else ():
            if ROBOT in name:
                continue  # one per robot that moves: the plan says which
            file = name.removeprefix(DEMO)
            paths = [f"{demo}/{file}" for demo in demos] if name.startswith(DEMO) else [name]
            expected |= dict.fromkeys(paths, stage)
    return expected


def _read(view: RunView, path: Path, load: Callable[[Path], Any]) -> Any:
    """`load(path)`, or None when the file is absent or cannot be read (then a problem)."""
    if not path.exists():
        return None
    try:
        return load(path)
    except UNREADABLE as error:
        view.problems[str(path.relative_to(view.root))] = f"cannot be read: {error}"
        return None


def _load_demo(view: RunView, run: RunFolder, demo: str) -> None:
    """A demonstration's files, each when present and readable."""
    for path, load, loaded in (
        (run.demo_path(demo, "tracks.npz"), PixelTracks.load, view.tracks),
        (run.demo_path(demo, "markers.csv"), MarkerPath.load, view.markers),
        (run.demo_path(demo, "poses.csv"), PosePath.load, view.poses),
        (run.plan_path(demo), Plan.load, view.plans),
        (run.replay_path(demo), ReplayResult.load, view.replays),
        (run.demo_path(demo, REPLAY_FRAMES_FILE), _replay_frames, view.replay_frames),
    ):
        found = _read(view, path, load)
        if found is not None:
            loaded[demo] = found


def _replay_frames(path: Path) -> ReplayFrames:
    arrays = read_npz(path)
    return ReplayFrames(arrays["times_s"], arrays["frames"])


def hand_demos(view: RunView) -> list[str]:
    """The demonstrations with reconstructed hand markers and segments."""
    return [
        demo
        for demo, markers in view.markers.items()
        if demo in view.segmentations and set(HAND_MARKERS) <= set(markers.marker_names)
    ]


def missing_stages(record: Mapping[str, Any]) -> list[str]:
    """The pipeline's stages that run.json does not record (not run, or not installed)."""
    return [stage for stage in STAGES if stage not in record.get("stages", {})]


def stage_rows(record: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The run.json record of each stage: plugin, parameters, seconds."""
    return [
        {
            "stage": stage,
            "plugin": entry["name"],
            "seconds": entry.get("seconds"),
            "parameters": ", ".join(f"{k}={v}" for k, v in entry.get("parameters", {}).items()),
        }
        for stage, entry in record.get("stages", {}).items()
    ]


# --- runs the notebooks make themselves --------------------------------------------------


def make_run(
    scene_dir: Path,
    stages: Iterable[str],
    out_dir: Path,
    progress: Progress = no_progress,
    choices: Mapping[str, StageChoice] | None = None,
) -> Path:
    """Run `stages` (with default plugins unless `choices` says otherwise) into `out_dir`.

    A stage already recorded in out_dir's run.json is not run again: the run folder is the
    cache of the notebooks' default runs.
    """
    run = RunFolder(Path(out_dir))
    scene = load_scene(Path(scene_dir))
    done = run.read_record().get("stages", {})
    if "scene" not in run.read_record():
        run.start(scene.root)
    pipeline = Pipeline(PluginManager.discover(), choices, progress)
    for stage in stages:
        if stage not in done:
            pipeline.run_stage(stage, scene, run)
    return run.root


def default_run_dir(scene_dir: Path, purpose: str) -> Path:
    """Where a notebook keeps the run it makes itself when given none."""
    return Path(tempfile.gettempdir()) / f"workbench-notebook-{purpose}-{Path(scene_dir).name}"


def resolve_run(
    given: str,
    scene_dir: Path,
    stages: Iterable[str],
    purpose: str,
    progress: Progress,
    choices: Mapping[str, StageChoice] | None = None,
) -> Path:
    """The run folder `given` (a path), or else a run of `stages` (default plugins unless
    `choices` says otherwise) this notebook makes itself on `scene_dir` (kept in the
    temporary folder and reused)."""
    if given.strip():
        return Path(given.strip()).expanduser()
    return make_run(scene_dir, stages, default_run_dir(scene_dir, purpose), progress, choices)


def throttled_progress(show: Callable[[str], None], steps: int = 10) -> Progress:
    """A Progress that calls `show(text)` only when a label starts or passes a 1/steps mark."""
    shown: dict[str, int] = {}

    def progress(label: str, done: int, total: int) -> None:
        mark = int(steps * done / total) if total else 0
        if shown.get(label) != mark:
            shown[label] = mark
            show(f"{label}: {done}/{total}")

    return progress


def stage_key(*parts: Any) -> str:
    """A short stable key of a stage's inputs (names, parameters, upstream folders)."""
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def merge_runs(sources: Iterable[Path], target: Path) -> None:
    """Copy every stage's files of `sources` into `target` and merge their run.json records."""
    target.mkdir(parents=True, exist_ok=True)
    record = RunFolder(target).read_record()
    for source in sources:
        for path in source.rglob("*"):
            if path.is_file() and path.name != "run.json" and not path.name.endswith(".part"):
                destination = target / path.relative_to(source)
                destination.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, destination)
        other = RunFolder(source).read_record()
        for key, value in other.items():
            if key == "stages":
                record.setdefault("stages", {}).update(value)
            else:
                record.setdefault(key, value)
    write_json(RunFolder(target).record_path, record)


def run_stage_cached(
    manager: PluginManager,
    scene: Scene,
    stage: str,
    choice: StageChoice,
    upstream: Iterable[Path],
    cache_dir: Path,
    progress: Progress = no_progress,
) -> Path:
    """The run folder holding `stage` run with `choice` on the upstream stages' folders.

    Each folder is named by a key of the scene, the choice and the upstream folders, so the
    same inputs are never run twice (also across sessions): moving a slider back is free.
    """
    upstream = list(upstream)
    key = stage_key(str(scene.root), stage, choice.name, choice.parameters, upstream)
    folder = cache_dir / f"{stage}-{key}"
    if stage in RunFolder(folder).read_record().get("stages", {}):
        return folder
    cache_dir.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{stage}-", dir=cache_dir))
    try:
        merge_runs(upstream, work)
        RunFolder(work).start(scene.root)
        Pipeline(manager, {stage: choice}, progress).run_stage(stage, scene, RunFolder(work))
        shutil.rmtree(folder, ignore_errors=True)
        os.replace(work, folder)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return folder
