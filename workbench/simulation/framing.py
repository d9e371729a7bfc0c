"""Whether a recipe's cameras see the carton where it rests.

A demonstration is only worth filming if the cameras see the carton at each of its rests:
the pipeline poses it from three markers seen by both cameras, and a rest it cannot pose is
refused by the planner (where the carton stands is unknown). `unseen_rests` renders the
middle frame of every rest of every demonstration (the robots at home, the demonstrator's
hand where the demonstration has it) and reads which markers show, as the renderer's truth
does (`record.marker_visibility`: a third of a marker's disc in view).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import groupby

import pybullet as p

from workbench.simulation.camera import Camera, render
from workbench.simulation.cell import CellConfig, build_cell
from workbench.simulation.paths import hand_path
from workbench.simulation.recipe import Recipe
from workbench.simulation.record import TrackedMarker, marker_centres, marker_visibility
from workbench.simulation.simulate import at_home, demo_plan

MIN_SHARED_MARKERS = 3
"""Markers both cameras must see at a rest: the fewest a pose is found from."""


@dataclass(frozen=True)
class UnseenRest:
    """A rest at whose middle `frame` the cameras share only `shared` markers."""

    demo: str
    frame: int
    shared: tuple[str, ...]

    def text(self) -> str:
        seen = ", ".join(self.shared) or "none"
        return f"{self.demo}, frame {self.frame}: markers seen by every camera: {seen}"


def rest_frames(labels: list[str]) -> list[int]:
    """The middle frame of every run of "rest" labels."""
    middles, start = [], 0
    for label, run in groupby(labels):
        length = len(list(run))
        if label == "rest":
            middles.append(start + length // 2)
        start += length
    return middles


def unseen_rests(recipe: Recipe, min_shared: int = MIN_SHARED_MARKERS) -> list[UnseenRest]:
    """The rests of the recipe's demonstrations at which fewer than `min_shared` of the
    carton's markers are seen by every camera."""
    client = p.connect(p.DIRECT)
    try:
        cell = build_cell(CellConfig.from_recipe(recipe), client)
        try:
            cameras = [Camera.from_spec(spec, recipe.video) for spec in recipe.cameras]
            markers = [
                TrackedMarker(m.name, cell.carton_markers[m.name], recipe.object.marker_radius_m)
                for m in recipe.object.markers
            ]
            unseen = []
            for index, demo in enumerate(recipe.demonstrations):
                at_home(recipe, cell)
                path = demo_plan(recipe, index)
                hands, gaps_m = (
                    hand_path(path, recipe.video.fps, recipe.hand.approach_opening_m)
                    if recipe.hand and path.motions
                    else ([None] * len(path.labels), [0.0] * len(path.labels))
                )
                for frame in rest_frames(path.labels):
                    cell.set_carton_pose(path.T_world_from_object[frame])
                    cell.set_hand(hands[frame], gaps_m[frame])
                    cell.sync_markers()
                    shared = _shared_markers(cameras, recipe, client, markers, frame)
                    if len(shared) < min_shared:
                        unseen.append(UnseenRest(demo.name, frame, shared))
            return unseen
        finally:
            cell.close()
    finally:
        p.disconnect(client)


def _shared_markers(
    cameras: list[Camera],
    recipe: Recipe,
    client: int,
    markers: list[TrackedMarker],
    frame: int,
) -> tuple[str, ...]:
    """The markers every camera sees as the cell stands now."""
    centres = marker_centres(client, markers)
    seen = None
    for camera in cameras:
        _, segmentation = render(camera.wide(), recipe.lighting, client)
        rows = marker_visibility(frame, camera, segmentation, markers, centres)
        names = {row.marker for row in rows if row.visible}
        seen = names if seen is None else seen & names
    return tuple(sorted(seen or ()))
