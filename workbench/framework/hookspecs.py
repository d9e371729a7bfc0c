"""The plugin hooks of the workbench (pluggy project name "workbench"): the contract of every
stage, stated once, in each hook's docstring.

Each registration hook returns the named implementations (`StageImplementation` records) a
plugin provides for one stage; the plugin manager collects them all, so several coexist and
one is picked by name. The stage table (table.py) names each stage's hook. A plugin module
declares the hook API it was written for as `WORKBENCH_HOOK_API = 1`. Every stage method
takes `progress`, a callable `progress(label, done, total)` told how far long work has got.

The pipeline checks each stage's output against the contract stated here before it passes
it on (workbench/framework/contracts.py): output that breaks it is a MalformedOutputError. A
stage method that cannot work on its input raises StageInputError (PlanningError for a
planner that finds no feasible motion), saying what was found and what to check.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    from workbench.framework.stages import StageImplementation
    from workbench.vision.video import VideoSource

HOOK_API_VERSION = 1
"""The hook API version this core implements; plugins declaring another are refused."""

hookspec = pluggy.HookspecMarker("workbench")
hookimpl = pluggy.HookimplMarker("workbench")


@hookspec
def workbench_trackers() -> Iterable[StageImplementation]:
    """Trackers: factory(**parameters) returns an object with
    ``track(videos, markers, fps, progress) -> PixelTracks``.

    :param videos: (in ``track``) the recording's VideoSource per camera name.
    :param markers: MarkerSpec list (name, RGB colour) of the markers to follow.
    :return: PixelTracks indexed [camera, marker, frame] of the recording's cameras and the
        markers asked for, in order, and every frame; pixels with the origin at the image's
        top-left, integer coordinates at pixel centres, finite where visible or predicted.
        A camera that sees no marker in any frame is a StageInputError.

    Extra input (declare it in ``StageImplementation.inputs``): ``other_colours``, the RGB
    colours of the scene's other markers, which may be in view without being followed (the
    robots' calibration marker).
    """


@hookspec
def workbench_calibrators() -> Iterable[StageImplementation]:
    """Calibrators: ``calibrate(scene, progress) -> Calibration``.

    Input: each robot's calibration recording (videos, robot.csv positions in metres in that
    robot's frame). Output: 11 DLT coefficients per camera (pixels, top-left origin) and
    every robot's rigid 4x4 transform to the reference robot's frame (metres; the reference
    robot's the identity).
    """


@hookspec
def workbench_reconstructors() -> Iterable[StageImplementation]:
    """Reconstructors: ``reconstruct(tracks, calibration, scene, progress)``
    ``-> (MarkerPath, PosePath)``.

    Input: PixelTracks of one demonstration and the Calibration. Output: 3D marker positions
    with their reprojection residuals (metres, pixels) and the object's pose per frame
    (metres, quaternions x, y, z, w), in the reference robot's frame, for every frame 0..F-1
    of the tracks (finite where valid). No frame posed is a StageInputError.
    """


@hookspec
def workbench_segmenters() -> Iterable[StageImplementation]:
    """Segmenters: ``segment(poses, box_size_m, progress) -> Segmentation``.

    Input: a PosePath (metres, seconds, reference robot frame) and the object's box extents
    (metres, along its x, y, z). Output: the ordered rest, constrained and unconstrained
    segments (inclusive frame ranges covering frames 0..F-1, each after the one before) and
    the support planes [nx, ny, nz, d], n.x + d = 0, unit normals.
    """


@hookspec
def workbench_bundle_selectors() -> Iterable[StageImplementation]:
    """Bundle selectors: ``select(scene, calibration, poses, progress) -> TrajectoryBundle``.

    Input: the PosePath of every demonstration (reference robot frame, metres). Output: the
    members aligned by progress, their mean and envelope (metres), each member's cost and
    feasibility for the robots, and the member chosen (or None when none is feasible).
    Extra input (declare it in ``StageImplementation.inputs``): ``markers``, every
    demonstration's MarkerPath (object and hand markers), by name.
    """


@hookspec
def workbench_planners() -> Iterable[StageImplementation]:
    """Planners: ``plan(scene, calibration, demo, poses, segmentation, progress) -> Plan``.

    Called once per demonstration. Output: operations per robot with gripper poses (metres,
    each robot's own frame), joint trajectories (radians), gripper openings (metres) and times
    (seconds): at least one operation, robots of the scene only, times that never go back.
    Extra inputs (declare them in ``StageImplementation.inputs``): ``markers``, the
    demonstration's MarkerPath; ``bundle``, the bundle selector's TrajectoryBundle (its
    ``selected`` the member chosen; None when the run has no bundle).
    """


@hookspec
def workbench_executors() -> Iterable[StageImplementation]:
    """Executors: ``execute(scene, plan, poses, segmentation, progress, world=world)``
    ``-> ReplayResult``.

    Input: the plan, the demonstration it was made from (its PosePath and Segmentation) and
    the World to simulate: where the object truly starts (reference robot frame), from the
    scene's truth/ or from the reconstruction, as ``world.source`` says. Output: the replayed
    object path and its errors against the demonstration's goal ("reconstructed"; metres,
    degrees), and the events of the replay. The pipeline adds the error from the true goal.
    """


@hookspec(firstresult=True)
def workbench_open_video(path: Path) -> VideoSource | None:
    """Open a camera recording; return None when this plugin cannot read `path`.

    :param path: a video file or a folder of frames.
    :return: a VideoSource of RGB frames; the first plugin that can open it wins.
    """
