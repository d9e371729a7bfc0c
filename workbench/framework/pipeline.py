"""The pipeline: run the stages in order, each picked by name, each saving its output.

Every stage reads its inputs from the run folder and writes its output there, so the whole
pipeline and a single stage re-run on a saved run do exactly the same work.
"""

from __future__ import annotations

import inspect
import time
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import PluginError, SceneError
from workbench.framework.plugins import PluginManager
from workbench.framework.runfolder import RunFolder
from workbench.framework.stages import STAGES, ParameterValue, Progress, no_progress
from workbench.model import (
    Calibration,
    MarkerPath,
    PixelTracks,
    Plan,
    PosePath,
    Program,
    ReplayResult,
    Segmentations,
)
from workbench.model.codec import encode
from workbench.model.io import write_json
from workbench.scene import Scene, load_scene

Figures = dict[str, Any]


@dataclass
class StageChoice:
    """Which implementation of a stage to use (None: the default) and its parameters."""

    name: str | None = None
    parameters: dict[str, ParameterValue] = field(default_factory=dict)


def load_config(path: Path) -> dict[str, StageChoice]:
    """Read a run configuration: one table per stage with `name` and `parameters`."""
    try:
        settings = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SceneError(path, "configuration file not found") from None
    except tomllib.TOMLDecodeError as error:
        raise SceneError(path, f"not valid TOML ({error})") from None
    choices = {}
    for stage, table in settings.items():
        if stage not in STAGES or not isinstance(table, dict):
            raise SceneError(path, f"expected a table per stage, one of {STAGES}", field=stage)
        name, parameters = table.get("name"), table.get("parameters", {})
        if name is not None and not isinstance(name, str):
            raise SceneError(path, "expected an implementation name", field=f"{stage}.name")
        if not isinstance(parameters, dict):
            raise SceneError(path, "expected a table", field=f"{stage}.parameters")
        choices[stage] = StageChoice(name, parameters)
    return choices


def _track(tracker: Any, scene: Scene, run: RunFolder, progress: Progress) -> Figures:
    markers = [*scene.object.markers, *scene.hand_markers]
    figures = {}
    for demo, recording in scene.demonstrations.items():
        tracks = tracker.track(recording.videos, markers, scene.fps, progress)
        tracks.save(run.demo_path(demo, "tracks.npz"))
        figures[demo] = {
            "frames": tracks.frame_count,
            "visible_fraction": round(float(tracks.visible.mean()), 4),
        }
    return figures


def _calibrate(calibrator: Any, scene: Scene, run: RunFolder, progress: Progress) -> Figures:
    calibration = calibrator.calibrate(scene, progress)
    calibration.save(run.calibration_path)
    quality = calibration.quality
    rms = {
        f"{camera}.reprojection_rms_px": px for camera, px in quality.reprojection_rms_px.items()
    }
    return encode({**rms, "leave_one_out_rms_mm": quality.leave_one_out_rms_mm})


def _reconstruct(reconstructor: Any, scene: Scene, run: RunFolder, progress: Progress) -> Figures:
    calibration = Calibration.load(run.calibration_path)
    figures = {}
    for demo in scene.demonstrations:
        tracks = PixelTracks.load(run.demo_path(demo, "tracks.npz"))
        markers, poses = reconstructor.reconstruct(tracks, calibration, scene, progress)
        if scene.demonstrated_at_a_bench:
            markers = markers.transformed(scene.T_ref_from_demonstration)
            poses = poses.transformed(scene.T_ref_from_demonstration)
        markers.save(run.demo_path(demo, "markers.csv"))
        poses.save(run.demo_path(demo, "poses.csv"))
        figures[demo] = {"valid_pose_fraction": round(float(np.mean(poses.valid)), 4)}
    return figures


def _segment(segmenter: Any, scene: Scene, run: RunFolder, progress: Progress) -> Figures:
    segmentations = {
        demo: segmenter.segment(
            PosePath.load(run.demo_path(demo, "poses.csv")), scene.object.size_m, progress
        )
        for demo in scene.demonstrations
    }
    Segmentations(segmentations).save(run.segments_path)
    return {
        demo: [segment.kind for segment in found.segments] for demo, found in segmentations.items()
    }


def _accepted(method: Callable[..., Any], **inputs: Callable[[], Any]) -> dict[str, Any]:
    """The optional inputs (by keyword, each made on demand) that a stage's method takes."""
    names = inspect.signature(method).parameters
    return {name: make() for name, make in inputs.items() if name in names}


def _markers(run: RunFolder, demo: str) -> MarkerPath:
    return MarkerPath.load(run.demo_path(demo, "markers.csv"))


def _select(selector: Any, scene: Scene, run: RunFolder, progress: Progress) -> Figures:
    calibration = Calibration.load(run.calibration_path)
    poses = {demo: PosePath.load(run.demo_path(demo, "poses.csv")) for demo in scene.demonstrations}
    markers = _accepted(
        selector.select,
        markers=lambda: {demo: _markers(run, demo) for demo in scene.demonstrations},
    )
    bundle = selector.select(scene, calibration, poses, progress, **markers)
    bundle.save(run.bundle_path)
    return {
        "selected": bundle.selected,
        "members": {
            member.demo: {"cost_m2": member.cost_m2, "feasible": member.feasible}
            for member in bundle.members
        },
    }


def _plan(planner: Any, scene: Scene, run: RunFolder, progress: Progress) -> Figures:
    calibration = Calibration.load(run.calibration_path)
    segmentations = Segmentations.load(run.segments_path)
    figures = {}
    for demo in scene.demonstrations:
        poses = PosePath.load(run.demo_path(demo, "poses.csv"))
        markers = _accepted(planner.plan, markers=partial(_markers, run, demo))
        plan = planner.plan(
            scene, calibration, demo, poses, segmentations[demo], progress, **markers
        )
        plan.save(run.plan_path(demo))
        Program(scene.root, demo, plan).save(run.program_path(demo))
        figures[demo] = {
            "operations": [f"{op.kind} ({op.robot})" for op in plan.operations],
            "duration_s": round(float(plan.operations[-1].times_s[-1]), 2),
        }
    return figures


def _execute(executor: Any, scene: Scene, run: RunFolder, progress: Progress) -> Figures:
    return {
        demo: _replay(
            executor,
            scene,
            Plan.load(run.plan_path(demo)),
            run,
            demo,
            run.replay_path(demo),
            progress,
        )
        for demo in scene.demonstrations
    }


def replay_program(
    executor: Any, program: Path, out: Path, manager: PluginManager, progress: Progress
) -> Figures:
    """Replay a program.json, graded against the demonstration of the run folder holding it
    (RUN/<demo>/program.json); write the result to `out`."""
    saved = Program.load(program)
    scene = load_scene(saved.scene_root, open_video=manager.open_video)
    run = RunFolder(program.parent.parent)
    return _replay(executor, scene, saved.plan, run, saved.demo, out, progress)


def _replay(
    executor: Any,
    scene: Scene,
    plan: Plan,
    run: RunFolder,
    demo: str,
    out: Path,
    progress: Progress,
) -> Figures:
    """Replay one demonstration's plan, graded against the run's poses and segments; save the
    result to `out`."""
    poses = PosePath.load(run.demo_path(demo, "poses.csv"))
    segmentation = Segmentations.load(run.segments_path)[demo]
    result = executor.execute(scene, plan, poses, segmentation, progress)
    result.save(out)
    return replay_figures(result)


def replay_figures(result: ReplayResult) -> Figures:
    """The headline figures of a replay: goal errors, path deviations, slip, events."""
    return {
        **{
            f"{error.goal}_goal": {
                "position_mm": round(error.position_error_m * 1000, 2),
                "orientation_deg": round(error.orientation_error_deg, 2),
            }
            for error in result.goal_errors
        },
        "path_deviation_mm": {
            f"{d.segment} {d.kind}": round(d.mean_m * 1000, 1) for d in result.segment_deviations
        },
        "max_slip_mm": round(result.max_slip_m * 1000, 2),
        "events": [f"{event.kind} ({event.robot})" for event in result.events],
    }


STAGE_WORK: dict[str, Callable[[Any, Scene, RunFolder, Progress], Figures]] = {
    "tracker": _track,
    "calibrator": _calibrate,
    "reconstructor": _reconstruct,
    "segmenter": _segment,
    "bundle_selector": _select,
    "planner": _plan,
    "executor": _execute,
}


class Pipeline:
    """Runs stages chosen by name; unknown names fail before anything is written."""

    def __init__(
        self,
        manager: PluginManager,
        choices: Mapping[str, StageChoice] | None = None,
        progress: Progress = no_progress,
    ) -> None:
        self.manager = manager
        self.choices = dict(choices or {})
        self.progress = progress
        for stage, choice in self.choices.items():
            if choice.name is not None:
                manager.check_name(stage, choice.name)

    def _resolved(self, stage: str) -> tuple[Any, dict[str, Any]]:
        choice = self.choices.get(stage, StageChoice())
        implementation = self.manager.get(stage, choice.name)
        try:
            return implementation, implementation.resolve_parameters(choice.parameters)
        except ValueError as error:
            raise PluginError(f"{stage} '{implementation.name}': {error}") from None

    def implementation_object(self, stage: str) -> Any:
        """The chosen implementation of a stage, built with its parameters."""
        implementation, parameters = self._resolved(stage)
        return implementation.factory(**parameters)

    def run_stage(self, stage: str, scene: Scene, run: RunFolder) -> Figures:
        """Run one stage on the run folder's saved inputs and record it in run.json."""
        implementation, parameters = self._resolved(stage)
        worker = implementation.factory(**parameters)
        started = time.perf_counter()
        figures = STAGE_WORK[stage](worker, scene, run, self.progress)
        run.record_stage(
            stage, implementation.name, parameters, time.perf_counter() - started, figures
        )
        return figures

    def run(self, scene: Scene, out_dir: Path) -> Figures:
        """Run every stage in order on `scene`; returns and saves the headline figures."""
        run = RunFolder(Path(out_dir))
        run.start(scene.root)
        summary = {"scene": scene.name}
        for stage in STAGES:
            summary[stage] = self.run_stage(stage, scene, run)
        write_json(run.summary_path, summary)
        return summary
