"""What the notebooks share: reading a run folder, making a default run, and drawing figures.

No algorithm lives here. Every number drawn comes from a run folder's files (loaded with
`workbench.model`), from the scene's videos and robot.csv, or from a `workbench` function;
what this module adds is matplotlib drawing and tables of figures already computed.

Plotting uses matplotlib with the Agg backend: figures are rendered to static PNG images,
which need no display (headless servers, CI), survive `marimo export html` and are viewable
offline (no JavaScript plotting library fetched from a CDN).
"""

from __future__ import annotations

import hashlib
import io
import itertools
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")  # static images: headless, exportable, offline (see the module docstring)

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from workbench.errors import DataFileError, WorkbenchError
from workbench.framework.pipeline import Pipeline, StageChoice
from workbench.framework.plugins import PluginManager
from workbench.framework.runfolder import RunFolder
from workbench.framework.stages import Progress, no_progress
from workbench.framework.table import STAGES
from workbench.geometry import transform_points
from workbench.model import (
    BundleMember,
    Calibration,
    GoalError,
    MarkerPath,
    PixelTracks,
    Plan,
    PosePath,
    ReplayResult,
    Segment,
    Segmentation,
    Segmentations,
    TrajectoryBundle,
)
from workbench.model.io import read_npz, write_json
from workbench.robotics.hand import HAND_MARKERS, GripperPath, gripper_path
from workbench.scene import Scene, load_scene
from workbench.vision.calibrate import pixels_of

if TYPE_CHECKING:
    from workbench.robotics.hand_events import Carry

REPO = Path(__file__).resolve().parent.parent
SAMPLE_DATA = REPO / "sample_data"
KIND_COLOURS = {"rest": "#8c8c8c", "constrained": "#1f77b4", "unconstrained": "#ff7f0e"}
OPERATION_COLOURS = {
    "push": "#1f77b4",
    "pick_place": "#ff7f0e",
    "transit": "#8c8c8c",
    "regrasp": "#2ca02c",
    "handover": "#9467bd",
}
OTHER_OPERATION_COLOUR = "#17becf"
PHASE_COLOURS = {"approach": "#bcbd22", "transport": "#ff7f0e", "retreat": "#17becf"}
REPLAY_FRAMES_FILE = "replay_frames.npz"
FIGURE_DPI = 80

# Pass/fail tolerances of the report's metrics table (the project's accuracy targets).
TOLERANCES = {
    "reprojection_rms_px": 0.5,
    "leave_one_out_rms_mm": 2.0,
    "tracking_median_px": 0.5,
    "tracking_p95_px": 1.5,
    "position_rms_mm": 2.0,
    "orientation_rms_deg": 1.0,
    "replay_position_mm": 5.0,
    "replay_orientation_deg": 3.0,
    "path_deviation_unconstrained_mm": 10.0,
    "path_deviation_constrained_mm": 15.0,
    "slip_mm": 2.0,
}


# --- scenes and run folders --------------------------------------------------------------


def sample_scenes() -> dict[str, Path]:
    """The shipped scenes, by folder name."""
    return {path.parent.name: path.parent for path in sorted(SAMPLE_DATA.glob("*/scene.toml"))}


def cli_path(value: Any) -> Path | None:
    """A path given on the command line (`mo.cli_args()`), or None when not given."""
    if value is None or value == "" or isinstance(value, bool):
        return None
    return Path(str(value)).expanduser()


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


@dataclass(frozen=True)
class ReplayFrames:
    """Rendered snapshots of a replay: `frames` [K, H, W, 3] RGB at `times_s` [K]."""

    times_s: np.ndarray
    frames: np.ndarray


@dataclass
class RunView:
    """Whatever a run folder holds, loaded with the model classes (missing files: absent;
    unreadable replay files: a message in `problems`, by path)."""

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


def load_run(root: Path) -> RunView:
    """Load a run folder; raises WorkbenchError when it has no run.json."""
    run = RunFolder(Path(root))
    if not run.record_path.exists():
        raise WorkbenchError(f"{run.root}: not a run folder (no run.json)")
    record = run.read_record()
    scene, problem = None, ""
    try:
        scene = load_scene(run.scene_root())
    except WorkbenchError as error:
        problem = str(error)
    view = RunView(run.root, record, scene, problem)
    if run.calibration_path.exists():
        view.calibration = Calibration.load(run.calibration_path)
    for folder in sorted(path for path in run.root.iterdir() if path.is_dir()):
        demo = folder.name
        if (folder / "tracks.npz").exists():
            view.tracks[demo] = PixelTracks.load(folder / "tracks.npz")
        if (folder / "markers.csv").exists():
            view.markers[demo] = MarkerPath.load(folder / "markers.csv")
        if (folder / "poses.csv").exists():
            view.poses[demo] = PosePath.load(folder / "poses.csv")
        if run.plan_path(demo).exists():
            view.plans[demo] = Plan.load(run.plan_path(demo))
        _load_replay(view, run, demo)
    if run.segments_path.exists():
        view.segmentations = Segmentations.load(run.segments_path).demos
    if run.bundle_path.exists():
        view.bundle = TrajectoryBundle.load(run.bundle_path)
    return view


def _replay_frames(path: Path) -> ReplayFrames:
    arrays = read_npz(path)
    return ReplayFrames(arrays["times_s"], arrays["frames"])


def _load_replay(view: RunView, run: RunFolder, demo: str) -> None:
    """A demonstration's replay.json and replay_frames.npz, each when present and readable."""
    for path, load, loaded in (
        (run.replay_path(demo), ReplayResult.load, view.replays),
        (run.demo_path(demo, REPLAY_FRAMES_FILE), _replay_frames, view.replay_frames),
    ):
        if path.exists():
            try:
                loaded[demo] = load(path)
            except (DataFileError, KeyError) as error:
                view.problems[str(path)] = f"cannot be read: {error}"


def hand_demos(view: RunView) -> list[str]:
    """The demonstrations with reconstructed hand markers and segments."""
    return [
        demo
        for demo, markers in view.markers.items()
        if demo in view.segmentations and set(HAND_MARKERS) <= set(markers.marker_names)
    ]


def true_opening(scene: Scene, demo: str) -> np.ndarray | None:
    """The true gripper opening [frame] (m) of truth/<demo>/gripper.csv; None without it."""
    from workbench.grading.truth import load_true_gripper

    truth = load_true_gripper(scene.root, demo)
    if truth is None:
        return None
    opening = np.full(truth.frames.max() + 1, np.nan)
    opening[truth.frames] = truth.opening_m
    return opening


def video_frame(scene: Scene, recording: str, camera: str, frame: int) -> np.ndarray:
    """One RGB frame of a demonstration (or, failing that, a calibration) recording."""
    source = scene.demonstrations.get(recording) or scene.calibrations[recording]
    video = source.videos[camera]
    frame = int(np.clip(frame, 0, video.frame_count - 1))
    return next(iter(video.frames(frame, frame + 1)))


def marker_colours(scene: Scene | None, names: list[str]) -> dict[str, tuple[float, ...]]:
    """Each marker's colour from scene.toml (matplotlib RGB 0..1), tab10 when unknown."""
    known = {}
    if scene is not None:
        for marker in (*scene.object.markers, *scene.hand_markers):
            known[marker.name] = tuple(channel / 255 for channel in marker.color_rgb)
    palette = plt.get_cmap("tab10")
    return {name: known.get(name, palette(i % 10)) for i, name in enumerate(names)}


# --- calibration grid: observed pixels and reprojections ---------------------------------


@dataclass(frozen=True)
class GridView:
    """A robot's grid points (reference frame, m), observed and reprojected pixels per camera."""

    robot: str
    points_m: np.ndarray
    observed_px: dict[str, np.ndarray]
    reprojected_px: dict[str, np.ndarray]

    def residuals_px(self, camera: str) -> np.ndarray:
        return np.linalg.norm(self.reprojected_px[camera] - self.observed_px[camera], axis=-1)


def calibration_grids(view: RunView, manager: PluginManager | None = None) -> list[GridView]:
    """The grid observations of the run's calibrator, reprojected by the saved calibration.

    The calibrator's own `observe` (the `dlt` plugin has one) finds the marker pixels again
    from the calibration videos; a calibrator without it gives no grid figures.
    """
    if view.scene is None or view.calibration is None or "calibrator" not in view.record["stages"]:
        return []
    entry = view.record["stages"]["calibrator"]
    manager = manager or PluginManager.discover()
    try:
        worker = manager.get("calibrator", entry["name"]).create(entry["parameters"])
    except WorkbenchError:
        return []
    if not hasattr(worker, "observe") or not hasattr(worker, "colour_tolerances"):
        return []
    from workbench.vision.blobs import ColourMatch

    colour = ColourMatch.from_rgb(
        view.scene.calibration_marker.color_rgb, **worker.colour_tolerances
    )
    grids = []
    for robot, recording in view.scene.calibrations.items():
        grid = worker.observe(recording, colour, no_progress)
        if robot not in view.calibration.robots:
            continue
        points = transform_points(view.calibration.robots[robot].T_ref_from_robot, grid.points_m)
        reprojected = {
            camera: pixels_of(view.calibration, camera, points) for camera in grid.pixels_px
        }
        grids.append(GridView(robot, points, dict(grid.pixels_px), reprojected))
    return grids


# --- drawing -----------------------------------------------------------------------------


def png(figure: Figure) -> bytes:
    """The figure as PNG bytes; the figure is closed."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=FIGURE_DPI, bbox_inches="tight")
    plt.close(figure)
    return buffer.getvalue()


def _image_axes(image: np.ndarray, title: str, width_in: float = 5.0) -> tuple[Figure, Any]:
    height, width = image.shape[:2]
    figure, axes = plt.subplots(figsize=(width_in, width_in * height / width + 0.4))
    axes.imshow(image)
    axes.set_title(title, fontsize=9)
    axes.set_axis_off()
    return figure, axes


def tracks_on_frame(
    image: np.ndarray,
    tracks: PixelTracks,
    camera: str,
    frame: int,
    colours: Mapping[str, Any],
    trail_frames: int = 20,
    zoom_px: float = 60.0,
) -> Figure:
    """A video frame with each marker: detected (circle) or predicted (square), its recent
    path and its name; the view is cropped to the markers plus `zoom_px` (0: whole frame)."""
    c = tracks.camera_names.index(camera)
    figure, axes = _image_axes(image, f"{camera}, frame {frame}: o detected, □ predicted")
    start = max(0, frame - trail_frames)
    for m, name in enumerate(tracks.marker_names):
        colour = colours[name]
        trail = tracks.pixels_px[c, m, start : frame + 1]
        axes.plot(trail[:, 0], trail[:, 1], "-", color=colour, linewidth=1, alpha=0.7)
        u, v = tracks.pixels_px[c, m, frame]
        if not np.isfinite(u):
            continue
        if tracks.visible[c, m, frame]:
            axes.plot(u, v, "o", markersize=9, markerfacecolor="none", color="white", mew=2.5)
            axes.plot(u, v, "o", markersize=9, markerfacecolor="none", color=colour, mew=1.5)
        else:
            axes.plot(u, v, "s", markersize=12, markerfacecolor="none", color="black", mew=2.5)
            axes.plot(u, v, "s", markersize=12, markerfacecolor="none", color=colour, mew=1.5)
        axes.annotate(name, (u, v), xytext=(6, -6), textcoords="offset points", fontsize=7)
    seen = tracks.pixels_px[c, :, frame]
    seen = seen[np.all(np.isfinite(seen), axis=-1)]
    if zoom_px and len(seen):
        low, high = seen.min(axis=0) - zoom_px, seen.max(axis=0) + zoom_px
        axes.set_xlim(max(low[0], 0), min(high[0], image.shape[1]))
        axes.set_ylim(min(high[1], image.shape[0]), max(low[1], 0))
    return figure


def visibility_chart(tracks: PixelTracks, frame: int | None = None) -> Figure:
    """Per camera, each marker's state over the frames: detected, predicted or lost."""
    cameras = len(tracks.camera_names)
    figure, axes = plt.subplots(
        cameras, 1, figsize=(6, 0.35 * len(tracks.marker_names) * cameras + 0.8), squeeze=False
    )
    state = np.where(tracks.visible, 2, np.where(tracks.predicted, 1, 0))
    colours = matplotlib.colors.ListedColormap(["#d62728", "#ffbf00", "#2ca02c"])
    for c, camera in enumerate(tracks.camera_names):
        ax = axes[c, 0]
        ax.imshow(state[c], aspect="auto", cmap=colours, vmin=0, vmax=2, interpolation="nearest")
        ax.set_yticks(range(len(tracks.marker_names)), tracks.marker_names, fontsize=7)
        ax.set_title(f"{camera}: green detected, amber predicted, red lost", fontsize=8)
        if frame is not None:
            ax.axvline(frame, color="black", linewidth=1)
    axes[-1, 0].set_xlabel("frame")
    figure.tight_layout()
    return figure


def grid_on_frame(image: np.ndarray, grid: GridView, camera: str) -> Figure:
    """A calibration frame with the grid's observed pixels (o) and reprojections (+)."""
    rms = float(np.sqrt(np.nanmean(grid.residuals_px(camera) ** 2)))
    figure, axes = _image_axes(
        image, f"{grid.robot}, {camera}: o observed, + reprojected (RMS {rms:.2f} px)"
    )
    observed, reprojected = grid.observed_px[camera], grid.reprojected_px[camera]
    axes.plot(observed[:, 0], observed[:, 1], "o", mfc="none", color="cyan", markersize=7)
    axes.plot(reprojected[:, 0], reprojected[:, 1], "+", color="red", markersize=7)
    return figure


def residual_bars(grids: list[GridView]) -> Figure:
    """Reprojection residual (px) of every grid point, per robot and camera."""
    figure, axes = plt.subplots(figsize=(6, 2.4))
    offset = 0
    for grid in grids:
        cameras = list(grid.observed_px)
        width = 0.8 / len(cameras)
        for index, camera in enumerate(cameras):
            residuals = grid.residuals_px(camera)
            x = offset + np.arange(len(residuals)) + index * width
            axes.bar(x, residuals, width=width, label=f"{grid.robot} {camera}")
        offset += len(grid.points_m) + 1
    axes.set_xlabel("grid point")
    axes.set_ylabel("residual (px)")
    axes.set_title("reprojection residual per grid point", fontsize=9)
    axes.legend(fontsize=7)
    figure.tight_layout()
    return figure


def _axes_3d(title: str, size: tuple[float, float] = (5.0, 4.2)) -> tuple[Figure, Any]:
    figure = plt.figure(figsize=size)
    return figure, _labelled_3d(figure.add_subplot(projection="3d"), title)


def _labelled_3d(axes: Any, title: str) -> Any:
    """3D axes titled, their axes named in metres."""
    axes.set_title(title, fontsize=9)
    axes.set_xlabel("x (m)", fontsize=7)
    axes.set_ylabel("y (m)", fontsize=7)
    axes.set_zlabel("z (m)", fontsize=7)
    axes.tick_params(labelsize=6)
    return axes


def _equal_aspect(axes: Any, points: np.ndarray) -> None:
    points = points[np.all(np.isfinite(points), axis=-1)]
    if len(points) == 0:
        return
    centre = (points.max(axis=0) + points.min(axis=0)) / 2
    half = max(float((points.max(axis=0) - points.min(axis=0)).max()) / 2, 0.01)
    axes.set_xlim(centre[0] - half, centre[0] + half)
    axes.set_ylim(centre[1] - half, centre[1] + half)
    axes.set_zlim(centre[2] - half, centre[2] + half)


def robot_frames(calibration: Calibration, grids: list[GridView]) -> Figure:
    """Each robot's base frame (x red, y green, z blue) and grid in the reference frame."""
    figure, axes = _axes_3d(f"robot frames in the reference frame ({calibration.reference_robot})")
    everything = [np.zeros((1, 3))]
    for grid in grids:
        axes.scatter(*grid.points_m.T, s=6, label=f"{grid.robot} grid")
        everything.append(grid.points_m)
    length = 0.1
    for robot, entry in calibration.robots.items():
        transform = entry.T_ref_from_robot
        origin = transform[:3, 3]
        for axis, colour in zip(range(3), ("red", "green", "blue"), strict=True):
            tip = origin + length * transform[:3, axis]
            axes.plot(*np.stack([origin, tip]).T, color=colour, linewidth=2)
        axes.text(*origin, f" {robot}", fontsize=8)
        everything.append(origin[None])
    _equal_aspect(axes, np.concatenate(everything))
    axes.legend(fontsize=7)
    return figure


def _plane_patch(points: np.ndarray, plane: np.ndarray, margin_m: float = 0.02) -> np.ndarray:
    """Corners of a rectangle on `plane` under `points` (for drawing only)."""
    normal, offset = plane[:3], plane[3]
    on_plane = points - (points @ normal + offset)[:, None] * normal
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    first = np.cross(normal, helper)
    first /= np.linalg.norm(first)
    second = np.cross(normal, first)
    centre = on_plane.mean(axis=0)
    a, b = (on_plane - centre) @ first, (on_plane - centre) @ second
    corners = [(a.min(), b.min()), (a.max(), b.min()), (a.max(), b.max()), (a.min(), b.max())]
    return np.array(
        [
            centre
            + (s + math.copysign(margin_m, s)) * first
            + (t + math.copysign(margin_m, t)) * second
            for s, t in corners
        ]
    )


def _valid_positions(poses: PosePath) -> np.ndarray:
    """The path's positions [frame, xyz], NaN where the pose is invalid."""
    return np.where(poses.valid[:, None], poses.positions_m, np.nan)


def _segment_points(poses: PosePath, segment: Segment) -> np.ndarray:
    """The valid positions of the path's frames in `segment` (start to end, inclusive)."""
    inside = (poses.frames >= segment.start) & (poses.frames <= segment.end) & poses.valid
    return poses.positions_m[inside]


def segments_3d(poses: PosePath, segmentation: Segmentation, title: str) -> Figure:
    """The object path coloured by segment kind, with the constrained segments' planes."""
    figure, axes = _axes_3d(title)
    positions = _valid_positions(poses)
    axes.plot(*positions.T, color="#cccccc", linewidth=0.8)
    shown = set()
    for segment in segmentation.segments:
        points = _segment_points(poses, segment)
        if len(points) == 0:
            continue
        label = None if segment.kind in shown else segment.kind
        shown.add(segment.kind)
        colour = KIND_COLOURS[segment.kind]
        if segment.kind == "rest":
            axes.scatter(*points.mean(axis=0), color=colour, s=30, label=label)
        else:
            axes.plot(*points.T, color=colour, linewidth=2.5, label=label)
        if segment.plane is not None:
            patch = Poly3DCollection([_plane_patch(points, segment.plane)], alpha=0.25)
            patch.set_facecolor(colour)
            axes.add_collection3d(patch)
    _equal_aspect(axes, positions)
    axes.legend(fontsize=7)
    return figure


def speed_profile(poses: PosePath, segmentation: Segmentation | None, title: str) -> Figure:
    """Object speed over time (finite differences of the path), segments shaded by kind."""
    figure, axes = plt.subplots(figsize=(6, 2.4))
    positions = _valid_positions(poses)
    speed = np.linalg.norm(np.gradient(positions, poses.times_s, axis=0), axis=-1)
    axes.plot(poses.times_s, speed, color="black", linewidth=1)
    if segmentation is not None:
        time_of = dict(zip(poses.frames.tolist(), poses.times_s.tolist(), strict=True))
        shown = set()
        for segment in segmentation.segments:
            start, end = time_of.get(segment.start), time_of.get(segment.end)
            if start is None or end is None:
                continue
            label = None if segment.kind in shown else segment.kind
            shown.add(segment.kind)
            axes.axvspan(start, end, color=KIND_COLOURS[segment.kind], alpha=0.25, label=label)
            axes.axvline(start, color="black", linewidth=0.5, linestyle=":")
        axes.legend(fontsize=7, loc="upper right")
    axes.set_xlabel("time (s)")
    axes.set_ylabel("speed (m/s)")
    axes.set_title(title, fontsize=9)
    figure.tight_layout()
    return figure


def _member_label(member: BundleMember, chosen: bool) -> str:
    selected = " (selected)" if chosen else ""
    return f"{member.demo}{selected}{'' if member.feasible else ' infeasible'}"


def _member_paths(axes: Any, bundle: TrajectoryBundle, paths: np.ndarray) -> None:
    """Each member's path (`paths` [member, sample, xyz]), the selected one thick."""
    for member, path in zip(bundle.members, paths, strict=True):
        chosen = member.demo == bundle.selected
        axes.plot(
            *path.T,
            linewidth=3 if chosen else 1,
            alpha=1.0 if chosen else 0.6,
            label=_member_label(member, chosen),
        )


def bundle_paths(bundle: TrajectoryBundle) -> Figure:
    """Every member's aligned path, the chosen one highlighted, the mean dashed."""
    figure, axes = _axes_3d(f"trajectory bundle: selected {bundle.selected}")
    _member_paths(axes, bundle, bundle.member_positions_m)
    axes.plot(*bundle.mean_m.T, "k--", linewidth=1, label="mean")
    _equal_aspect(axes, bundle.member_positions_m.reshape(-1, 3))
    axes.legend(fontsize=7)
    return figure


def hand_bundle_paths(bundle: TrajectoryBundle) -> Figure:
    """A hand bundle: for the tool point and each hand marker, every member's aligned path,
    the selected one thick."""
    parts = {"tool point": bundle.member_positions_m}
    parts |= dict(zip(bundle.components, bundle.component_positions_m, strict=True))
    columns = 2
    rows = math.ceil(len(parts) / columns)
    figure = plt.figure(figsize=(4.2 * columns, 3.8 * rows))
    for index, (name, paths) in enumerate(parts.items()):
        axes = _labelled_3d(figure.add_subplot(rows, columns, index + 1, projection="3d"), name)
        _member_paths(axes, bundle, paths)
        _equal_aspect(axes, paths.reshape(-1, 3))
    figure.axes[0].legend(fontsize=7)
    figure.suptitle(f"hand trajectory bundle: selected {bundle.selected}", fontsize=10)
    figure.tight_layout()
    return figure


def _runs(labels: list[str]) -> list[tuple[str, int, int]]:
    """The runs of equal labels: (label, first index, last index)."""
    runs, start = [], 0
    for label, group in itertools.groupby(labels):
        count = len(list(group))
        runs.append((label, start, start + count - 1))
        start += count
    return runs


def opening_timeline(
    gripper: GripperPath,
    carries: list[Carry],
    title: str,
    truth_opening: np.ndarray | None = None,
) -> Figure:
    """The hand's gripper opening (mm) over the frames, the phases shaded, grasp and release
    marked; the true opening (`truth_opening` [frame], m) drawn thin when given."""
    from workbench.robotics.hand_events import phases

    figure, axes = plt.subplots(figsize=(6, 2.4))
    frames = gripper.frames
    shown: set[str] = set()
    for phase, first, last in _runs(phases(carries, len(frames))):
        if phase in PHASE_COLOURS:
            axes.axvspan(
                frames[first] - 0.5,
                frames[last] + 0.5,
                color=PHASE_COLOURS[phase],
                alpha=0.2,
                label=_kind_label(phase, shown),
            )
    axes.plot(frames, 1000 * gripper.opening_m, color="black", linewidth=1.2, label="hand")
    if truth_opening is not None:
        axes.plot(1000 * truth_opening, color="#d62728", linewidth=0.6, label="truth")
    for carry in carries:
        for event, style in (("grasp", "--"), ("release", ":")):
            axes.axvline(
                frames[getattr(carry, event)],
                color="black",
                linewidth=1,
                linestyle=style,
                label=_kind_label(event, shown),
            )
    axes.set_xlabel("frame")
    axes.set_ylabel("opening (mm)")
    axes.set_title(title, fontsize=9)
    axes.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    figure.tight_layout()
    return figure


def bundle_envelope(bundle: TrajectoryBundle) -> Figure:
    """The bundle's envelope (largest member distance from the mean) along progress."""
    figure, axes = plt.subplots(figsize=(6, 2.0))
    axes.plot(bundle.progress, 1000 * bundle.envelope_m, color="black")
    axes.set_xlabel("progress")
    axes.set_ylabel("envelope (mm)")
    axes.set_title("bundle envelope", fontsize=9)
    figure.tight_layout()
    return figure


def operation_colour(kind: str) -> str:
    """The colour of an operation kind (one colour for kinds a third-party planner adds)."""
    return OPERATION_COLOURS.get(kind, OTHER_OPERATION_COLOUR)


def _kind_label(kind: str, shown: set[str]) -> str | None:
    """The legend label of `kind` the first time it is drawn, None after."""
    if kind in shown:
        return None
    shown.add(kind)
    return kind


def plan_duration_s(plan: Plan) -> float:
    """When the plan's last operation ends (s)."""
    return max(float(op.times_s[-1]) for op in plan.operations)


def plan_timeline(plan: Plan, title: str) -> Figure:
    """Each robot's operations as bars from start to end time, coloured by kind."""
    figure, axes = plt.subplots(figsize=(6, 0.5 * len(plan.robots) + 1.2))
    duration_s = plan_duration_s(plan)
    shown: set[str] = set()
    for op in plan.operations:
        lane = plan.robots.index(op.robot)
        start, end = float(op.times_s[0]), float(op.times_s[-1])
        axes.barh(
            lane,
            end - start,
            left=start,
            height=0.6,
            color=operation_colour(op.kind),
            edgecolor="black",
            linewidth=0.5,
            label=_kind_label(op.kind, shown),
        )
        if end - start > 0.1 * duration_s:
            axes.text((start + end) / 2, lane, op.kind, ha="center", va="center", fontsize=7)
    axes.set_yticks(range(len(plan.robots)), plan.robots)
    axes.set_ylim(len(plan.robots) - 0.4, -0.6)
    axes.set_xlabel("time (s)")
    axes.set_title(title, fontsize=9)
    axes.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    figure.tight_layout()
    return figure


def tool_paths_3d(
    plan: Plan, calibration: Calibration, poses: PosePath | None, title: str
) -> Figure:
    """Every operation's tool path in the reference frame (each robot's positions mapped by
    its T_ref_from_robot), coloured by kind, over the demonstrated object path (dashed)."""
    figure, axes = _axes_3d(title)
    everything = []
    if poses is not None:
        demonstrated = _valid_positions(poses)
        axes.plot(*demonstrated.T, "k--", linewidth=1, label="object, demonstrated")
        everything.append(demonstrated)
    shown: set[str] = set()
    for op in plan.operations:
        points = transform_points(calibration.robots[op.robot].T_ref_from_robot, op.positions_m)
        axes.plot(
            *points.T,
            color=operation_colour(op.kind),
            linewidth=1.8,
            label=_kind_label(op.kind, shown),
        )
        everything.append(points)
    _equal_aspect(axes, np.concatenate(everything))
    axes.legend(fontsize=7)
    return figure


def replay_top_view(
    replay: ReplayResult, poses: PosePath, segmentation: Segmentation | None, title: str
) -> Figure:
    """Top view of the replayed object path (black) over the demonstrated one (grey), the
    moving segments coloured by kind and labelled with their mean / largest deviation."""
    figure, axes = plt.subplots(figsize=(5.5, 4.4))
    demonstrated = _valid_positions(poses)
    axes.plot(*demonstrated[:, :2].T, color="#cccccc", linewidth=4, label="demonstrated")
    segments = segmentation.segments if segmentation is not None else []
    shown: set[str] = set()
    for deviation in replay.segment_deviations:
        if deviation.segment >= len(segments):
            continue
        points = _segment_points(poses, segments[deviation.segment])
        if len(points) == 0:
            continue
        axes.plot(
            *points[:, :2].T,
            color=KIND_COLOURS.get(deviation.kind, OTHER_OPERATION_COLOUR),
            linewidth=4,
            alpha=0.6,
            label=_kind_label(deviation.kind, shown),
        )
        axes.annotate(
            f"{deviation.segment}: {1000 * deviation.mean_m:.1f} / {1000 * deviation.max_m:.1f} mm",
            points[len(points) // 2, :2],
            xytext=(8, 8),
            textcoords="offset points",
            fontsize=7,
            arrowprops={"arrowstyle": "-", "linewidth": 0.5},
        )
    replayed = _valid_positions(replay.path)
    axes.plot(*replayed[:, :2].T, color="black", linewidth=1, label="replayed")
    for path, marker, label in (
        (demonstrated, "x", "demonstrated end"),
        (replayed, "o", "replayed end"),
    ):
        last = path[np.all(np.isfinite(path), axis=-1)][-1:]
        axes.plot(*last[:, :2].T, marker, color="black", markersize=6, label=label)
    axes.set_aspect("equal", adjustable="datalim")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_title(f"{title}\nsegment: mean / largest deviation", fontsize=9)
    axes.legend(fontsize=7)
    figure.tight_layout()
    return figure


def replay_snapshots(frames: ReplayFrames, title: str, columns: int = 4) -> Figure:
    """The replay's rendered snapshots in a grid, each titled with its time."""
    count = len(frames.frames)
    columns = min(columns, count)
    rows = math.ceil(count / columns)
    height, width = frames.frames.shape[1:3]
    size = 2.4
    figure, axes = plt.subplots(
        rows, columns, figsize=(size * columns, size * rows * height / width + 0.5), squeeze=False
    )
    for ax in axes.flat:
        ax.set_axis_off()
    for ax, image, time_s in zip(axes.flat, frames.frames, frames.times_s, strict=False):
        ax.imshow(image)
        ax.set_title(f"{time_s:.1f} s", fontsize=8)
    figure.suptitle(title, fontsize=9)
    figure.tight_layout()
    return figure


# --- tables of figures -------------------------------------------------------------------


def calibration_rows(calibration: Calibration) -> list[dict[str, Any]]:
    rows = [
        {
            "item": f"camera {name}",
            "figure": "reprojection RMS (px)",
            "value": camera.reprojection_rms_px,
        }
        for name, camera in calibration.cameras.items()
    ]
    rows += [
        {"item": f"robot {name}", "figure": "grid fit RMS (mm)", "value": 1000 * robot.rms_m}
        for name, robot in calibration.robots.items()
    ]
    quality = calibration.quality
    figures = {"leave_one_out_rms_mm": quality.leave_one_out_rms_mm, **quality.extras}
    rows += [{"item": "quality", "figure": key, "value": value} for key, value in figures.items()]
    return [dict(row, value=round(float(row["value"]), 4)) for row in rows]


def tracking_rows(demo: str, tracks: PixelTracks) -> list[dict[str, Any]]:
    return [
        {
            "demo": demo,
            "camera": camera,
            "marker": marker,
            "visible_fraction": round(float(tracks.visible[c, m].mean()), 3),
            "predicted_fraction": round(float(tracks.predicted[c, m].mean()), 3),
            "lost_frames": int((~tracks.visible[c, m] & ~tracks.predicted[c, m]).sum()),
        }
        for c, camera in enumerate(tracks.camera_names)
        for m, marker in enumerate(tracks.marker_names)
    ]


def segment_rows(demo: str, segmentation: Segmentation, poses: PosePath | None) -> list[dict]:
    time_of = {}
    if poses is not None:
        time_of = dict(zip(poses.frames.tolist(), poses.times_s.tolist(), strict=True))
    rows = []
    for segment in segmentation.segments:
        start, end = time_of.get(segment.start), time_of.get(segment.end)
        rows.append(
            {
                "demo": demo,
                "kind": segment.kind,
                "start": segment.start,
                "end": segment.end,
                "duration_s": None if start is None or end is None else round(end - start, 3),
                "plane": None if segment.plane is None else np.round(segment.plane, 4).tolist(),
                "residual_mm": None
                if segment.residual_m is None
                else round(1000 * segment.residual_m, 3),
            }
        )
    return rows


def bundle_rows(bundle: TrajectoryBundle) -> list[dict[str, Any]]:
    return [
        {
            "demo": member.demo,
            "selected": member.demo == bundle.selected,
            "cost_m2": round(member.cost_m2, 6),
            "feasible": member.feasible,
            "reason": member.reason,
        }
        for member in bundle.members
    ]


def plan_rows(plan: Plan) -> list[dict[str, Any]]:
    """One row per operation: kind, robot, start and end time, waypoints, description."""
    return [
        {
            "operation": op.kind,
            "robot": op.robot,
            "start_s": round(float(op.times_s[0]), 2),
            "end_s": round(float(op.times_s[-1]), 2),
            "waypoints": len(op.times_s),
            "description": op.description,
        }
        for op in plan.operations
    ]


def _events_text(replay: ReplayResult) -> str:
    return "; ".join(
        f"{event.time_s:.2f} s {event.kind} ({event.robot or 'cell'}): {event.detail}"
        for event in replay.events
    )


def replay_rows(replay: ReplayResult) -> list[dict[str, str]]:
    """The replay's figures: goal errors, deviation per segment, slip, events, feedback,
    uncalibrated error (values as text: one column of mixed kinds)."""
    rows = []
    for error in replay.goal_errors:
        rows += [
            (f"final position error vs {error.goal} goal (mm)", 1000 * error.position_error_m),
            (f"final orientation error vs {error.goal} goal (deg)", error.orientation_error_deg),
        ]
    rows += [
        (
            f"segment {d.segment} ({d.kind}) path deviation mean / largest (mm)",
            f"{1000 * d.mean_m:.2f} / {1000 * d.max_m:.2f}",
        )
        for d in replay.segment_deviations
    ]
    rows += [
        ("largest slip while held (mm)", 1000 * replay.max_slip_m),
        ("events", _events_text(replay) or "none"),
        ("feedback used", str(replay.feedback_used)),
        ("uncalibrated error (mm)", 1000 * replay.uncalibrated_error_m),
    ]
    return [
        {"figure": name, "value": f"{value:.2f}" if isinstance(value, float) else value}
        for name, value in rows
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


def _check(metric: str, value: float, tolerance: float, source: str) -> dict[str, Any]:
    return {
        "metric": metric,
        "value": round(value, 4),
        "tolerance": f"<= {tolerance}",
        "result": "pass" if value <= tolerance else "FAIL",
        "source": source,
    }


def _note(metric: str, text: str) -> dict[str, Any]:
    return {"metric": metric, "value": text, "tolerance": "", "result": "", "source": ""}


def _goal(replay: ReplayResult, name: str) -> GoalError | None:
    return next((error for error in replay.goal_errors if error.goal == name), None)


def demonstrated_goal(replay: ReplayResult) -> GoalError | None:
    """The replay's final error against the demonstrated goal: the true one when known, else
    the reconstructed one."""
    return _goal(replay, "truth") or _goal(replay, "reconstructed")


def replay_metric_rows(demo: str, replay: ReplayResult) -> list[dict[str, Any]]:
    """A replay graded against the tolerances: the final pose against the demonstrated goal
    (truth when present), the mean path deviation per segment, the slip; events noted."""
    goal = demonstrated_goal(replay)
    source = f"{demo}/replay.json"
    rows = []
    if goal is not None:
        rows += [
            _check(
                f"replay {demo} final position error vs {goal.goal} goal (mm)",
                1000 * goal.position_error_m,
                TOLERANCES["replay_position_mm"],
                source,
            ),
            _check(
                f"replay {demo} final orientation error vs {goal.goal} goal (deg)",
                goal.orientation_error_deg,
                TOLERANCES["replay_orientation_deg"],
                source,
            ),
        ]
    rows += [
        _check(
            f"replay {demo} segment {d.segment} ({d.kind}) mean path deviation (mm)",
            1000 * d.mean_m,
            TOLERANCES[f"path_deviation_{d.kind}_mm"],
            source,
        )
        for d in replay.segment_deviations
    ]
    rows.append(
        _check(
            f"replay {demo} largest slip (mm)",
            1000 * replay.max_slip_m,
            TOLERANCES["slip_mm"],
            source,
        )
    )
    rows.append(_note(f"replay {demo} events", _events_text(replay) or "none"))
    return rows


def metric_rows(view: RunView) -> list[dict[str, Any]]:
    """The run's headline figures, graded against the tolerances (truth/ where it exists)."""
    from workbench.grading.truth import load_demo_truth, reconstruction_errors, tracking_errors

    rows = []
    if view.calibration is not None:
        for name, camera in view.calibration.cameras.items():
            rows.append(
                _check(
                    f"calibration {name} reprojection RMS (px)",
                    camera.reprojection_rms_px,
                    TOLERANCES["reprojection_rms_px"],
                    "calibration.json",
                )
            )
        if not math.isnan(view.calibration.quality.leave_one_out_rms_mm):
            rows.append(
                _check(
                    "calibration leave-one-out RMS (mm)",
                    view.calibration.quality.leave_one_out_rms_mm,
                    TOLERANCES["leave_one_out_rms_mm"],
                    "calibration.json",
                )
            )
    for stage, entry in view.record.get("stages", {}).items():
        for demo, figures in entry.get("figures", {}).items():
            if isinstance(figures, dict):
                for key, value in figures.items():
                    if isinstance(value, int | float) and not isinstance(value, bool):
                        rows.append(
                            {
                                "metric": f"{stage} {demo} {key}",
                                "value": value,
                                "tolerance": "",
                                "result": "",
                                "source": "run.json",
                            }
                        )
    for demo, replay in view.replays.items():
        rows += replay_metric_rows(demo, replay)
    truth_root = view.scene.root / "truth" if view.scene is not None else None
    if truth_root is None or not truth_root.is_dir():
        return rows
    for demo in view.demos:
        if not (truth_root / demo).is_dir():
            continue
        try:
            truth = load_demo_truth(view.scene.root, demo)
        except (OSError, KeyError, ValueError) as error:
            rows.append(_note(f"truth/{demo}", f"cannot be read: {type(error).__name__} {error}"))
            continue
        if demo in view.tracks:
            errors = tracking_errors(view.tracks[demo], truth)
            source = f"truth/{demo}"
            rows.append(
                _check(
                    f"tracking {demo} median error (px)",
                    errors["median_px"],
                    TOLERANCES["tracking_median_px"],
                    source,
                )
            )
            rows.append(
                _check(
                    f"tracking {demo} 95th percentile error (px)",
                    errors["p95_px"],
                    TOLERANCES["tracking_p95_px"],
                    source,
                )
            )
        if demo in view.markers and demo in view.poses:
            errors = reconstruction_errors(view.markers[demo], view.poses[demo], truth)
            source = f"truth/{demo}"
            rows.append(
                _check(
                    f"object {demo} position RMS (mm)",
                    errors["position_rms_mm"],
                    TOLERANCES["position_rms_mm"],
                    source,
                )
            )
            rows.append(
                _check(
                    f"object {demo} orientation RMS (deg)",
                    errors["orientation_rms_deg"],
                    TOLERANCES["orientation_rms_deg"],
                    source,
                )
            )
    return rows


def _goal_text(goal: GoalError | None) -> str:
    if goal is None:
        return ""
    return f"{1000 * goal.position_error_m:.2f} / {goal.orientation_error_deg:.2f}"


def _comparison_row(demo: str, label: str, view: RunView) -> dict[str, Any]:
    replay, plan = view.replays.get(demo), view.plans.get(demo)
    row = {
        "demo": demo,
        "run": label,
        "planner": view.record.get("stages", {}).get("planner", {}).get("name", ""),
        "vs true goal (mm / deg)": "",
        "vs reconstructed goal (mm / deg)": "",
        "mean path deviation, worst segment (mm)": "",
        "largest slip (mm)": "",
        "plan duration (s)": "" if plan is None else f"{plan_duration_s(plan):.2f}",
        "result": "no replay",
    }
    if replay is None:
        return row
    goal = demonstrated_goal(replay)
    passed = (
        goal is not None
        and 1000 * goal.position_error_m <= TOLERANCES["replay_position_mm"]
        and goal.orientation_error_deg <= TOLERANCES["replay_orientation_deg"]
    )
    deviations = [1000 * d.mean_m for d in replay.segment_deviations]
    return row | {
        "vs true goal (mm / deg)": _goal_text(_goal(replay, "truth")),
        "vs reconstructed goal (mm / deg)": _goal_text(_goal(replay, "reconstructed")),
        "mean path deviation, worst segment (mm)": f"{max(deviations):.2f}" if deviations else "",
        "largest slip (mm)": f"{1000 * replay.max_slip_m:.2f}",
        "result": "pass" if passed else "FAIL",
    }


def comparison_rows(runs: Mapping[str, RunView]) -> list[dict[str, Any]]:
    """Per demonstration, a row per run (by label): its planner (run.json), the final error
    against the true and the reconstructed goal, the worst segment's mean path deviation, the
    largest slip, the plan's duration, and pass or FAIL of the final error against the
    tolerances (the true goal when known, else the reconstructed one)."""
    demos = dict.fromkeys(demo for view in runs.values() for demo in view.demos)
    return [_comparison_row(demo, label, view) for demo in demos for label, view in runs.items()]


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """A Markdown table of `rows` (static HTML once rendered: survives export as is)."""
    if not rows:
        return "_(none)_"
    columns = list(rows[0])
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        cells = ["" if row.get(c) is None else str(row.get(c)) for c in columns]
        lines.append("| " + " | ".join(cell.replace("|", "/") for cell in cells) + " |")
    return "\n".join(lines)


def throttled_progress(show: Callable[[str], None], steps: int = 10) -> Progress:
    """A Progress that calls `show(text)` only when a label starts or passes a 1/steps mark."""
    shown: dict[str, int] = {}

    def progress(label: str, done: int, total: int) -> None:
        mark = int(steps * done / total) if total else 0
        if shown.get(label) != mark:
            shown[label] = mark
            show(f"{label}: {done}/{total}")

    return progress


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


# --- each stage's pictures, as (PNG, alt text) pairs -------------------------------------

Picture = tuple[bytes, str]


def calibration_pictures(view: RunView, grids: list[GridView]) -> list[Picture]:
    """Grid observations vs reprojections per robot and camera, residuals, robot frames."""
    pictures = []
    for grid in grids:
        first_rest = int(view.scene.calibrations[grid.robot].robot_points.frames[0])
        for camera in grid.observed_px:
            image = video_frame(view.scene, grid.robot, camera, first_rest)
            pictures.append(
                (
                    png(grid_on_frame(image, grid, camera)),
                    f"figure: calibration grid {grid.robot} {camera}",
                )
            )
    if grids:
        pictures.append((png(residual_bars(grids)), "figure: calibration residuals"))
    pictures.append((png(robot_frames(view.calibration, grids)), "figure: robot frames"))
    return pictures


def tracking_pictures(
    view: RunView, demo: str, frame: int, zoom_px: float = 60.0, chart: bool = True
) -> list[Picture]:
    """The tracked markers on each camera's frame, and the visibility chart."""
    tracks = view.tracks[demo]
    colours = marker_colours(view.scene, tracks.marker_names)
    pictures = [
        (
            png(
                tracks_on_frame(
                    video_frame(view.scene, demo, camera, frame),
                    tracks,
                    camera,
                    frame,
                    colours,
                    zoom_px=zoom_px,
                )
            ),
            f"figure: tracks on {camera} frame {frame} ({demo})",
        )
        for camera in tracks.camera_names
    ]
    if chart:
        pictures.append(
            (png(visibility_chart(tracks, frame)), f"figure: tracking visibility ({demo})")
        )
    return pictures


def segment_pictures(view: RunView, demo: str) -> list[Picture]:
    """The object path coloured by segment kind with planes, and the speed profile."""
    poses, segmentation = view.poses[demo], view.segmentations.get(demo)
    pictures = []
    if segmentation is not None:
        pictures.append(
            (
                png(segments_3d(poses, segmentation, f"{demo}: object path by segment")),
                f"figure: segments 3D ({demo})",
            )
        )
    pictures.append(
        (
            png(speed_profile(poses, segmentation, f"{demo}: speed")),
            f"figure: speed profile ({demo})",
        )
    )
    return pictures


def plan_pictures(view: RunView, demo: str) -> list[Picture]:
    """The plan's timeline per robot and, with the robot frames, its tool paths in 3D."""
    plan = view.plans[demo]
    pictures = [(png(plan_timeline(plan, f"{demo}: plan")), f"figure: plan timeline ({demo})")]
    if view.calibration is not None:
        figure = tool_paths_3d(
            plan, view.calibration, view.poses.get(demo), f"{demo}: tool path (reference frame)"
        )
        pictures.append((png(figure), f"figure: tool path 3D ({demo})"))
    return pictures


def replay_pictures(view: RunView, demo: str) -> list[Picture]:
    """The replayed object path against the demonstrated one, and the replay's snapshots."""
    replay, pictures = view.replays[demo], []
    if demo in view.poses:
        figure = replay_top_view(
            replay, view.poses[demo], view.segmentations.get(demo), f"{demo}: replayed object path"
        )
        pictures.append((png(figure), f"figure: replay path ({demo})"))
    frames = view.replay_frames.get(demo)
    if frames is not None and len(frames.frames):
        figure = replay_snapshots(frames, f"{demo}: replay snapshots")
        pictures.append((png(figure), f"figure: replay snapshots ({demo})"))
    return pictures


def bundle_pictures(bundle: TrajectoryBundle) -> list[Picture]:
    return [
        (png(bundle_paths(bundle)), "figure: bundle paths"),
        (png(bundle_envelope(bundle)), "figure: bundle envelope"),
    ]


def hand_bundle_pictures(bundle: TrajectoryBundle) -> list[Picture]:
    """The hand bundle's paths per hand marker and for the tool point."""
    return [(png(hand_bundle_paths(bundle)), "figure: hand bundle paths")]


def opening_pictures(view: RunView, demo: str) -> list[Picture]:
    """The gripper opening the demonstrator's hand gives, with its grasp, release and phases
    (`workbench.robotics.hand_events`), over the true opening when the scene has it."""
    from workbench.robotics.hand_events import carries

    gripper = gripper_path(view.markers[demo], view.scene.hand.geometry)
    carried = carries(gripper, view.segmentations[demo], view.scene.fps)
    figure = opening_timeline(
        gripper, carried, f"{demo}: gripper opening", true_opening(view.scene, demo)
    )
    return [(png(figure), f"figure: gripper opening ({demo})")]


# --- the controls every stage notebook opens with (marimo passed in: the package and this
# module's drawing code never import it) ------------------------------------------------


def show(mo: Any, pictures: Iterable[Picture]) -> Any:
    """Figures side by side, wrapping; alt texts name them in the exported HTML."""
    return mo.hstack([mo.image(data, alt=alt) for data, alt in pictures], wrap=True)


def run_field(mo: Any, default_scene: str) -> Any:
    """The run-folder text field, filled from `--run` on the command line."""
    return mo.ui.text(
        value=str(cli_path(mo.cli_args().get("run")) or ""),
        placeholder=f"empty: a run of sample_data/{default_scene} made by this notebook",
        label="run folder",
        full_width=True,
    )


def open_run(
    mo: Any,
    given: str,
    default_scene: str,
    stages: Iterable[str],
    purpose: str,
    choices: Mapping[str, StageChoice] | None = None,
) -> RunView:
    """The run folder typed in `given`, or one this notebook makes (with `choices` of
    implementations), loaded, with a spinner."""
    with mo.status.spinner(title="Loading the run") as spinner:
        run_dir = resolve_run(
            given,
            SAMPLE_DATA / default_scene,
            stages,
            purpose,
            throttled_progress(lambda text: spinner.update(subtitle=text)),
            choices,
        )
        return load_run(run_dir)
