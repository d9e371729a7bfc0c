"""Bad batches: no scenes, paths that are no scene, clashing scenes, the batch folder, the
engine's options and an unreachable cluster; and the workers of a parallel render."""

from __future__ import annotations

import shutil
from pathlib import Path

from bad_input.case import RECIPES, Case


def batch_of(*words: str) -> tuple[str, ...]:
    return ("batch", *words, "--no-report")


def second_tiny_scene(root: Path) -> None:
    """A copy of the tiny scene beside it, with the same name."""
    shutil.copytree(root / "scene", root / "scene2")


BATCH_CASES = [
    Case("batch of no scene", batch_of("--out", "{out}"), ("expects at least one scene folder",)),
    Case(
        "batch of a folder holding no scene",
        batch_of("{run}", "--out", "{out}"),
        ("holds no scene", "no scene.toml in it nor in any folder directly inside it"),
    ),
    Case("batch of a missing folder", batch_of("{root}/nothing", "--out", "{out}"), ("not found",)),
    Case(
        "batch of a file",
        batch_of("{scene}/scene.toml", "--out", "{out}"),
        ("scene.toml is a file", "expected a scene folder"),
    ),
    Case(
        "batch of two scenes of one name",
        batch_of("{scene}", "{root}/scene2", "--out", "{out}"),
        ("are both named 'tiny'", "rename one"),
        second_tiny_scene,
    ),
    Case(
        "batch folder is a file",
        batch_of("{scene}", "--out", "{scene}/scene.toml"),
        ("scene.toml is a file", "batch folder"),
    ),
    Case(
        "batch folder inside the scene",
        batch_of("{scene}", "--out", "{scene}/runs"),
        ("lies in the scene folder",),
    ),
    Case(
        "batch folder where nothing can be written",
        batch_of("{scene}", "--out", "/sys/workbench-batch"),
        ("cannot write in /sys",),
    ),
    Case(
        "batch on no workers",
        batch_of("{scene}", "--out", "{out}", "--workers", "0"),
        ("--workers expects a count of at least 1, found 0",),
    ),
    Case(
        "batch with negative retries",
        batch_of("{scene}", "--out", "{out}", "--retries", "-1"),
        ("--retries expects a count of at least 0, found -1",),
    ),
    Case(
        "batch with workers and a scheduler",
        batch_of("{scene}", "--out", "{out}", "--workers", "2", "--scheduler", "tcp://h:8786"),
        ("--workers sizes a local cluster", "give one of the two"),
    ),
    Case(
        "batch on an unreachable scheduler",
        batch_of("{scene}", "--out", "{out}", "--scheduler", "tcp://127.0.0.1:1"),
        ("cannot reach the Dask scheduler at tcp://127.0.0.1:1", "dask scheduler"),
    ),
    Case(
        "batch on a malformed scheduler address",
        batch_of("{scene}", "--out", "{out}", "--scheduler", "tcp://127.0.0.1"),
        ("cannot reach the Dask scheduler", "missing port number"),
    ),
    Case(
        "batch with an unknown tracker",
        batch_of("{scene}", "--out", "{out}", "--tracker", "nosuch"),
        ("unknown tracker 'nosuch'", "kalman-blob"),
    ),
    Case(
        "batch with a parameter out of its range",
        batch_of("{scene}", "--out", "{out}", "--set", "tracker.gate_sigma=-1"),
        ("gate_sigma", "expects a float > 0, found -1.0"),
    ),
    Case(
        "workers for one simulated scene",
        ("simulate", "{root}/recipe.toml", "{out}", "--workers", "2"),
        ("--workers renders a random family",),
        lambda root: shutil.copy(RECIPES / "push_pick_push.toml", root / "recipe.toml"),
    ),
    Case(
        "random family on no workers",
        ("simulate", "--random", "2", "--workers", "0", "{out}"),
        ("--workers expects a count of at least 1, found 0",),
    ),
]
