"""A case of the bad-input catalogue, the setups that change a case's folder, and snapshots
of folders to compare."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

Setup = Callable[[Path], None]

RECIPES = Path(__file__).parents[2] / "sample_data" / "recipes"


def no_setup(root: Path) -> None:
    """Leave the case's folder as made: the tiny scene and the earlier run."""


@dataclass(frozen=True)
class Case:
    """One bad input: `command` (placeholders as in tests/test_bad_input.py), the fragments
    its message must hold, the change `setup` makes to the case's folder first, and a plugin
    module to install beside the discovered ones for the command."""

    name: str
    command: tuple[str, ...]
    expected: tuple[str, ...]
    setup: Setup = no_setup
    plugin: ModuleType | None = None

    def words(self, root: Path, out: Path) -> list[str]:
        places = {"scene": root / "scene", "out": out, "run": root / "run", "root": root}
        return [word.format(**{k: str(v) for k, v in places.items()}) for word in self.command]


def edit_scene_toml(change: Callable[[str], str]) -> Setup:
    """A setup that rewrites the tiny scene's scene.toml text with `change`."""

    def setup(root: Path) -> None:
        file = root / "scene" / "scene.toml"
        file.write_text(change(file.read_text(encoding="utf-8")), encoding="utf-8")

    return setup


def write_earlier_run(root: Path) -> Path:
    """An earlier, finished run of the tiny scene: the folder a bad run must leave alone."""
    run = root / "run"
    (run / "demo1").mkdir(parents=True)
    record = {"scene": str((root / "scene").resolve()), "stages": {"tracker": {"name": "x"}}}
    (run / "run.json").write_text(json.dumps(record), encoding="utf-8")
    (run / "summary.json").write_text('{"scene": "tiny"}', encoding="utf-8")
    (run / "demo1" / "poses.csv").write_text("frame,t,x,y,z,qx,qy,qz,qw,valid\n")
    return run


def snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every file's bytes and every folder (None) under `folder`, by relative path."""
    if not folder.exists():
        return {}
    return {
        str(path.relative_to(folder)): path.read_bytes() if path.is_file() else None
        for path in sorted(folder.rglob("*"))
    }
