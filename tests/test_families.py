"""Random demonstration families: seeded, varied, physically plausible, rendered whole."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from workbench.framework.cli import main
from workbench.scene import load_scene
from workbench.simulation.families import FamilyRanges, random_recipe, render_family
from workbench.simulation.paths import object_path
from workbench.simulation.recipe import parse_recipe

SEEDS = range(200)
RANGES = FamilyRanges()
TABLE_TOP_M = 0.625


def demonstration_path(seed: int):
    recipe = parse_recipe(random_recipe(seed), Path(f"random-{seed}.toml"))
    start = recipe.object_start
    steps = recipe.demonstrations[0].steps
    path = object_path(steps, start.xy_m, start.yaw_deg, recipe.object.size_m, TABLE_TOP_M, 15.0)
    return recipe, path


def test_a_seed_gives_one_recipe_and_seeds_differ() -> None:
    assert random_recipe(5) == random_recipe(5)
    assert random_recipe(5)["demonstrations"] != random_recipe(6)["demonstrations"]


@pytest.mark.parametrize("seed", SEEDS[::20])
def test_every_recipe_is_valid_and_its_carton_stays_on_the_table_in_reach(seed: int) -> None:
    recipe, path = demonstration_path(seed)
    steps = recipe.demonstrations[0].steps
    moves = [step for step in steps if step.kind != "rest"]
    assert 1 <= len(moves) <= RANGES.operations[1]
    assert steps[0].kind == steps[-1].kind == "rest"
    bases = np.array([robot.base_position_m[:2] for robot in recipe.cell.robots.values()])
    centres = path.T_world_from_object[:, :2, 3]
    assert np.all(np.abs(centres - [0.5, 0.0]) <= [0.75 - 0.1, 0.5 - 0.1])  # on the table
    assert np.linalg.norm(centres[:, None] - bases[None], axis=2).min() >= RANGES.reach_m[0] - 0.01
    assert path.T_world_from_object[:, 2, 3].min() > TABLE_TOP_M  # never below the table top
    for step in moves:
        if step.kind == "slide":
            assert abs(step.turn_deg) <= RANGES.push_turn_deg


def test_every_carry_lands_the_carton_on_a_face_and_grasps_across_a_horizontal_axis() -> None:
    for seed in SEEDS:
        recipe, path = demonstration_path(seed)
        final = path.T_world_from_object[-1][:3, :3]
        assert np.max(np.abs(final[2])) == pytest.approx(1.0, abs=1e-6), seed  # a face down
        orientation = Rotation.from_euler("z", recipe.object_start.yaw_deg, degrees=True)
        for step in recipe.demonstrations[0].steps:
            if step.kind == "slide":
                orientation = Rotation.from_euler("z", step.turn_deg, degrees=True) * orientation
            elif step.kind == "carry":
                axis = orientation.as_matrix()[:, step.grasp_axis]
                assert abs(axis[2]) < 1e-6, seed  # grasped across a horizontal axis
                assert recipe.object.size_m[step.grasp_axis] <= RANGES.footprint_m[1]
                rotate = Rotation.from_euler("xyz", step.rotate_deg, degrees=True)
                orientation = rotate * orientation


def test_every_push_starts_and_ends_within_one_robots_reach() -> None:
    """A push cannot be handed over: some robot reaches both ends of every slide."""
    low, high = RANGES.reach_m
    for seed in SEEDS:
        recipe, _ = demonstration_path(seed)
        robots = recipe.cell.robots.values()
        xy = np.array(recipe.object_start.xy_m)
        for step in recipe.demonstrations[0].steps:
            if step.kind not in ("slide", "carry"):
                continue
            to = np.array(step.to_xy_m)
            if step.kind == "slide":
                reached = [
                    all(
                        low - 1e-3 <= np.linalg.norm(end - robot.base_position_m[:2]) <= high + 1e-3
                        for end in (xy, to)
                    )
                    for robot in robots
                ]
                assert any(reached), (seed, xy, to)
            xy = to


def test_the_family_covers_what_it_documents() -> None:
    recipes = [random_recipe(seed) for seed in SEEDS]
    steps = [step for recipe in recipes for step in recipe["demonstrations"][0]["steps"]]
    slides = [step for step in steps if step["kind"] == "slide"]
    carries = [step for step in steps if step["kind"] == "carry"]
    rolls = [c for c in carries if max(abs(c["rotate"][0]), abs(c["rotate"][1])) > 45]
    assert len(slides) > 100 and len(carries) > 100 and len(rolls) > 20
    assert max(abs(slide["turn"]) for slide in slides) > 55
    assert max(
        abs(Rotation.from_euler("xyz", c["rotate"], degrees=True).magnitude()) for c in carries
    ) > math.radians(170)
    counts = {
        sum(step["kind"] != "rest" for step in r["demonstrations"][0]["steps"]) for r in recipes
    }
    assert counts == {1, 2, 3, 4}
    assert 0 < sum(len(recipe["robots"]) == 2 for recipe in recipes) < len(recipes)
    rests = [step["frames"] for step in steps if step["kind"] == "rest"]
    assert min(rests) == RANGES.rest_frames[0] and max(rests) == RANGES.rest_frames[1]


TINY = {"video.width": 64, "video.height": 48, "lighting.shadow": False, "calibration.grid_n": 2}


def test_a_family_is_rendered_with_its_recipes_and_kept_when_unchanged(tmp_path: Path) -> None:
    (scene,) = render_family(tmp_path, 1, 7, overrides=TINY)
    assert scene == tmp_path / "random-7"
    loaded = load_scene(scene)
    assert loaded.name == "random-7" and (scene / "truth" / "demo" / "poses.csv").is_file()
    assert (
        "# rendered with video.width = 64" in (tmp_path / "recipes" / "random-7.toml").read_text()
    )
    stamp = (scene / "scene.toml").stat().st_mtime_ns
    render_family(tmp_path, 1, 7, overrides=TINY)
    assert (scene / "scene.toml").stat().st_mtime_ns == stamp  # the same recipe: not rendered again


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--random", "0", "{out}"], "--random expects a count of at least 1, found 0"),
        (["--random", "2", "{out}", "{out}"], "expects --random N OUT; found 2 paths"),
        (["{out}"], "expects RECIPE OUT (or --random N OUT); found 1 paths"),
        (["--random", "1", "--size", "wide", "{out}"], "--size expects WIDTHxHEIGHT"),
    ],
)
def test_bad_family_commands_are_one_clear_error(
    arguments: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    words = [word.replace("{out}", str(tmp_path / "family")) for word in arguments]
    assert main(["simulate", *words]) == 2
    error = capsys.readouterr().err
    assert message in error and "Traceback" not in error
    assert not (tmp_path / "family").exists()
