"""The work of each stage: read its inputs from the run folder, call the implementation, save
its output, return its headline figures. The stage table (table.py) names one per stage.

Every stage reads its inputs from the run folder and writes its output there, so the whole
pipeline and a single stage re-run on a saved run do exactly the same work.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import DataFileError, StageInputError, WorkbenchError, in_demonstration
from workbench.framework import contracts
from workbench.framework.runfolder import RunFolder
from workbench.framework.stages import Progress
from workbench.grading.replay import graded_against_truth, world_of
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
from workbench.model.codec import encode
from workbench.scene import Scene
from workbench.scene.recordings import Recording
from workbench.vision.sync import offsets_from_times

Figures = dict[str, Any]


@contextmanager
def demonstration(demo: str) -> Iterator[None]:
    """Work on one demonstration: a WorkbenchError raised inside is marked with `demo`."""
    try:
        yield
    except WorkbenchError as error:
        in_demonstration(error, demo)
        raise


@dataclass(frozen=True)
class StageJob:
    """One stage's run: the scene, the run folder, progress, and the extra inputs the chosen
    implementation declared (`StageImplementation.inputs`)."""

    scene: Scene
    run: RunFolder
    progress: Progress
    inputs: tuple[str, ...] = ()

    def poses(self, demo: str) -> PosePath:
        """The demonstration's saved poses, at least one frame posed."""
        path = self.run.demo_path(demo, "poses.csv")
        with demonstration(demo):
            return contracts.check_posed(PosePath.load(path), str(path))

    @functools.cached_property
    def segmentations(self) -> Segmentations:
        """segments.json, read once for the whole stage."""
        return Segmentations.load(self.run.segments_path)

    def segmentation(self, demo: str) -> Segmentation:
        """The demonstration's segmentation, from segments.json."""
        segmentations = self.segmentations
        if demo not in segmentations:
            raise DataFileError(
                f"{self.run.segments_path}: no segmentation of demonstration '{demo}' (it "
                f"holds {sorted(segmentations)}); run `workbench segment RUN` again"
            )
        return segmentations[demo]

    def calibration(self) -> Calibration:
        return Calibration.load(self.run.calibration_path)

    def extras(self, **makers: Callable[[], Any]) -> dict[str, Any]:
        """The declared extra inputs, each made on demand by its maker."""
        return {name: makers[name]() for name in self.inputs}


def track(tracker: Any, job: StageJob) -> Figures:
    scene = job.scene
    markers = [*scene.object.markers, *scene.hand_markers]
    names = [marker.name for marker in markers]
    figures = {}
    for demo, recording in scene.demonstrations.items():
        with demonstration(demo):
            extras = job.extras(other_colours=lambda: [scene.calibration_marker.color_rgb])
            found = tracker.track(recording.videos, markers, scene.fps, job.progress, **extras)
            tracks = contracts.check_tracks(found, recording, names, scene.fps)
        tracks = with_capture_offsets(tracks, recording, scene.fps)
        tracks.save(job.run.demo_path(demo, "tracks.npz"))
        figures[demo] = {
            "frames": tracks.frame_count,
            "visible_fraction": round(float(tracks.visible.mean()), 4),
        }
    return figures


def with_capture_offsets(tracks: PixelTracks, recording: Recording, fps: float) -> PixelTracks:
    """The tracks carrying their cameras' start offsets from the recording's capture times
    (`timestamps.csv`), when it has them."""
    if recording.frame_times_s is None:
        return tracks
    offsets = offsets_from_times(recording.frame_times_s, fps)
    starts = np.array([offsets[camera] for camera in tracks.camera_names])
    return dataclasses.replace(tracks, start_offsets_frames=starts)


def calibrate(calibrator: Any, job: StageJob) -> Figures:
    """The calibration's quality, its part common to every calibrator and its own extras."""
    scene = job.scene
    calibration = contracts.check_calibration(
        calibrator.calibrate(scene, job.progress),
        scene.camera_names,
        list(scene.robots),
        scene.reference_robot,
    )
    calibration.save(job.run.calibration_path)
    return encode(calibration.quality)


def reconstruct(reconstructor: Any, job: StageJob) -> Figures:
    scene, calibration = job.scene, job.calibration()
    tracker = job.run.read_record().get("stages", {}).get("tracker", {}).get("name")
    figures = {}
    for demo in scene.demonstrations:
        with demonstration(demo):
            path = job.run.demo_path(demo, "tracks.npz")
            tracks = PixelTracks.load(path)
            _check_tracks_input(tracks, path, scene, calibration, job.run)
            found = reconstructor.reconstruct(tracks, calibration, scene, job.progress)
            markers, poses = contracts.check_reconstruction(found, tracks, tracker)
        if scene.demonstrated_at_a_bench:
            markers = markers.transformed(scene.T_ref_from_demonstration)
            poses = poses.transformed(scene.T_ref_from_demonstration)
        markers.save(job.run.demo_path(demo, "markers.csv"))
        poses.save(job.run.demo_path(demo, "poses.csv"))
        figures[demo] = {"valid_pose_fraction": round(float(np.mean(poses.valid)), 4)}
    return figures


def _check_tracks_input(
    tracks: PixelTracks, path: Path, scene: Scene, calibration: Calibration, run: RunFolder
) -> None:
    """Refuse saved tracks without the scene's object markers, or of a camera the run's
    calibration.json does not hold."""
    object_markers = [marker.name for marker in scene.object.markers]
    if absent := [name for name in object_markers if name not in tracks.marker_names]:
        raise StageInputError(
            f"{path}: no tracks of the object markers {absent} (it holds "
            f"{tracks.marker_names}); run `workbench track SCENE --out RUN` again"
        )
    if missing := [name for name in tracks.camera_names if name not in calibration.cameras]:
        raise StageInputError(
            f"{run.calibration_path}: no calibration of the cameras {missing} the tracks hold "
            f"(it holds {sorted(calibration.cameras)}); run `workbench calibrate SCENE --out "
            "RUN` again"
        )


def segment(segmenter: Any, job: StageJob) -> Figures:
    size = job.scene.object.size_m
    segmentations = {}
    for demo in job.scene.demonstrations:
        poses = job.poses(demo)
        with demonstration(demo):
            found = segmenter.segment(poses, size, job.progress)
            segmentations[demo] = contracts.check_segmentation(found, poses)
    Segmentations(segmentations).save(job.run.segments_path)
    return {
        demo: [segment.kind for segment in found.segments] for demo, found in segmentations.items()
    }


def _markers(run: RunFolder, demo: str) -> MarkerPath:
    return MarkerPath.load(run.demo_path(demo, "markers.csv"))


def select(selector: Any, job: StageJob) -> Figures:
    demos = job.scene.demonstrations
    poses = {demo: job.poses(demo) for demo in demos}
    extras = job.extras(markers=lambda: {demo: _markers(job.run, demo) for demo in demos})
    found = selector.select(job.scene, job.calibration(), poses, job.progress, **extras)
    bundle = contracts.check_bundle(found, list(demos))
    bundle.save(job.run.bundle_path)
    return {
        "selected": bundle.selected,
        "members": {
            member.demo: {
                "cost_m2": member.cost_m2,
                "feasible": member.feasible,
                "reason": member.reason,
            }
            for member in bundle.members
        },
    }


def saved_bundle(run: RunFolder) -> TrajectoryBundle | None:
    """The bundle selector's output, None when the run has no bundle.json."""
    return TrajectoryBundle.load(run.bundle_path) if run.bundle_path.exists() else None


def plan(planner: Any, job: StageJob) -> Figures:
    """Plan every demonstration; with a bundle, `selected` marks the bundle selector's choice
    (no demonstration when no single robot can follow any member)."""
    from workbench.exports import timed_program, write_exports  # loads PyBullet

    scene, calibration = job.scene, job.calibration()
    bundle = saved_bundle(job.run)
    figures = {}
    for demo in scene.demonstrations:
        with demonstration(demo):
            segmentation, poses = job.segmentation(demo), job.poses(demo)
            extras = job.extras(
                markers=lambda demo=demo: _markers(job.run, demo), bundle=lambda: bundle
            )
            found = planner.plan(
                scene, calibration, demo, poses, segmentation, job.progress, **extras
            )
            found = contracts.check_plan(
                found, demo, list(scene.robots), scene.reference_robot, segmentation
            )
            program = timed_program(scene, demo, found)
        found = program.plan  # the timed plan: the replay follows the program's times
        found.save(job.run.plan_path(demo))
        write_exports(program, job.run.program_path(demo).parent)
        figures[demo] = {
            "operations": [f"{op.kind} ({op.robot})" for op in found.operations],
            "duration_s": round(float(found.operations[-1].times_s[-1]), 2),
            **({"selected": bundle.selected == demo} if bundle else {}),
        }
    return figures


def execute(executor: Any, job: StageJob) -> Figures:
    figures = {}
    for demo in job.scene.demonstrations:
        with demonstration(demo):
            plan = Plan.load(job.run.plan_path(demo))
            figures[demo] = replay(executor, job, plan, demo, job.run.replay_path(demo))
    return figures


def replay(executor: Any, job: StageJob, plan: Plan, demo: str, out: Path) -> Figures:
    """Replay one demonstration's plan in its world, graded against the run's poses and
    segments and, where the scene has it, against truth/; save the result to `out`."""
    with demonstration(demo):
        poses, segmentation = job.poses(demo), job.segmentation(demo)
        world = world_of(job.scene.root, demo, poses)
        found = executor.execute(job.scene, plan, poses, segmentation, job.progress, world=world)
        result = contracts.check_replay(found, demo, segmentation)
    result = graded_against_truth(dataclasses.replace(result, world=world), job.scene.root)
    result.save(out)
    return replay_figures(result)


def replay_figures(result: ReplayResult) -> Figures:
    """The headline figures of a replay: goal errors, path deviations, slip, the segments that
    fell short of their demonstrated end pose, events, and where the carton started."""
    return {
        **{
            f"{error.goal}_goal": {
                "position_mm": round(error.position_error_m * 1000, 2),
                "orientation_deg": round(error.orientation_error_deg, 2),
            }
            for error in result.goal_errors
        },
        "path_deviation_mm": {  # None: no operation of the plan follows that segment
            f"{d.segment} {d.kind}": None if np.isnan(d.mean_m) else round(d.mean_m * 1000, 1)
            for d in result.segment_deviations
        },
        "max_slip_mm": round(result.max_slip_m * 1000, 2),
        "shortfalls": [shortfall.text() for shortfall in result.shortfalls],
        "events": [f"{event.kind} ({event.robot})" for event in result.events],
        "world": result.world.source if result.world else None,
    }
