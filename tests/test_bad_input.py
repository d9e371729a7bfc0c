"""The catalogue of bad input: each case is one command a user could type on a broken scene,
recording, robot.csv, parameter, output folder, plugin output, program file or run folder.

Every case must exit with status 2 and one message naming the file, the field or the stage,
with no traceback; a fresh output folder must stay empty (or not exist), and an earlier run
folder must stay byte for byte as it was.

A case's command is a list of words in which `{scene}` (a copy of the tiny scene, changed by
the case's `setup`), `{out}` (the output folder), `{run}` (an earlier run folder) and `{root}`
(the case's folder) are replaced. A command holding `{out}` runs twice: into a fresh folder,
then into a copy of the earlier run.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from scenes import write_scene

from workbench.framework.cli import main

Setup = Callable[[Path], None]


def no_setup(root: Path) -> None:
    """Leave the case's folder as made: the tiny scene and the earlier run."""


@dataclass(frozen=True)
class Case:
    """One bad input: `command` (placeholders as in the module docstring), the fragments its
    message must hold, and the change `setup` makes to the case's folder first."""

    name: str
    command: tuple[str, ...]
    expected: tuple[str, ...]
    setup: Setup = no_setup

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


def run_command(words: list[str], capsys: pytest.CaptureFixture) -> tuple[int, str]:
    status = main(words)
    return status, capsys.readouterr().err


def assert_one_clear_error(status: int, message: str, case: Case) -> None:
    assert status == 2, message
    assert "Traceback" not in message, message
    assert message.count("workbench: error:") == 1, message
    for fragment in case.expected:
        assert fragment in message, f"{fragment!r} not in {message!r}"


# ---- Parameters and stage choices ----------------------------------------------------------

PARAMETER_CASES = [
    Case(
        "unknown executor parameter",
        ("run", "{scene}", "--out", "{out}", "--set", "executor.nosuch=1"),
        ("executor 'pybullet'", "unknown parameter ['nosuch']"),
    ),
    Case(
        "parameter of the wrong type",
        ("run", "{scene}", "--out", "{out}", "--set", "tracker.gate_sigma=abc"),
        ("gate_sigma", "expects a float, found 'abc'"),
    ),
    Case(
        "set without a stage",
        ("run", "{scene}", "--out", "{out}", "--set", "gate_sigma=4"),
        ("--set expects STAGE.PARAM=VALUE", "gate_sigma=4"),
    ),
    Case(
        "unknown stage implementation",
        ("run", "{scene}", "--out", "{out}", "--tracker", "nosuch"),
        ("unknown tracker 'nosuch'", "kalman-blob"),
    ),
]


def write_config(text: str) -> Setup:
    """A setup that writes `{root}/config.toml`."""
    return lambda root: (root / "config.toml").write_text(text, encoding="utf-8")


def run_with(*options: str) -> tuple[str, ...]:
    return ("run", "{scene}", "--out", "{out}", *options)


CONFIG = ("--config", "{root}/config.toml")

PARAMETER_CASES += [
    Case("parameter not a number", run_with("--set", "tracker.gate_sigma=nan"), ("gate_sigma",)),
    Case("parameter infinite", run_with("--set", "reconstructor.max_residual_px=inf"), ("inf",)),
    Case(
        "integer parameter given a fraction",
        run_with("--set", "reconstructor.min_markers=3.5"),
        ("min_markers", "expects an integer", "3.5"),
    ),
    Case(
        "boolean parameter given a word",
        run_with("--set", "calibrator.refine=maybe"),
        ("refine", "expects true or false", "maybe"),
    ),
    Case("set of an unknown stage", run_with("--set", "tracer.gate_sigma=4"), ("tracer",)),
    Case("set without a value", run_with("--set", "tracker.gate_sigma"), ("STAGE.PARAM=VALUE",)),
    Case("config file missing", run_with(*CONFIG), ("config.toml", "not found")),
    Case(
        "config not TOML",
        run_with(*CONFIG),
        ("config.toml", "not valid TOML"),
        write_config("[tracker\nname = 1"),
    ),
    Case(
        "config a folder",
        run_with("--config", "{scene}"),
        ("expected a configuration file, found a folder",),
    ),
    Case(
        "config not UTF-8",
        run_with(*CONFIG),
        ("config.toml", "expected UTF-8 text"),
        lambda root: (root / "config.toml").write_bytes(b"[tracker]\nname = '\xff'\n"),
    ),
    Case(
        "config of an unknown stage",
        run_with(*CONFIG),
        ("config.toml", "tracer"),
        write_config("[tracer]\nname = 'kalman-blob'\n"),
    ),
    Case(
        "config parameter of the wrong type",
        run_with(*CONFIG),
        ("gate_sigma", "expects a float", "[4]"),
        write_config("[tracker.parameters]\ngate_sigma = [4]\n"),
    ),
    Case(
        "config boolean for a number",
        run_with(*CONFIG),
        ("gate_sigma", "True"),
        write_config("[tracker.parameters]\ngate_sigma = true\n"),
    ),
    Case(
        "config implementation name not a string",
        run_with(*CONFIG),
        ("config.toml", "tracker.name"),
        write_config("[tracker]\nname = 3\n"),
    ),
    Case(
        "config unknown implementation",
        run_with(*CONFIG),
        ("unknown planner 'nosuch'",),
        write_config("[planner]\nname = 'nosuch'\n"),
    ),
    Case(
        "config parameters not a table",
        run_with(*CONFIG),
        ("config.toml", "tracker.parameters"),
        write_config("[tracker]\nparameters = 4\n"),
    ),
]


def write_in_run(name: str, content: bytes | str) -> Setup:
    """A setup that writes `content` to `{run}/name` (a folder when content is None)."""

    def setup(root: Path) -> None:
        path = root / "run" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.unlink(missing_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")

    return setup


def remove_scene_file(name: str) -> Setup:
    return lambda root: (root / "scene" / name).unlink()


OUTPUT_FOLDER_CASES = [
    Case(
        "out is a file",
        ("run", "{scene}", "--out", "{scene}/scene.toml"),
        ("scene.toml is a file",),
    ),
    Case(
        "out under a file",
        ("run", "{scene}", "--out", "{scene}/scene.toml/run"),
        ("cannot make the run folder", "scene.toml is a file"),
    ),
    Case(
        "out is the scene folder",
        ("run", "{scene}", "--out", "{scene}"),
        ("holds files but no run.json", "not a run folder"),
    ),
    Case(
        "out holds other files",
        ("run", "{scene}", "--out", "{root}"),
        ("holds files but no run.json",),
    ),
    Case(
        "out where nothing can be written",
        ("run", "{scene}", "--out", "/sys/workbench-run"),
        ("/sys", "Permission denied"),
    ),
    Case(
        "a stage's out is a file",
        ("track", "{scene}", "--out", "{scene}/scene.toml"),
        ("scene.toml is a file",),
    ),
]

RUN_FOLDER_CASES = [
    Case("stage on a folder that is no run", ("segment", "{scene}"), ("no scene recorded",)),
    Case("stage on a missing folder", ("plan", "{root}/nothing"), ("no scene recorded",)),
    Case(
        "run.json not JSON",
        ("segment", "{run}"),
        ("run.json", "not valid JSON"),
        write_in_run("run.json", "{"),
    ),
    Case(
        "run.json without the scene",
        ("segment", "{run}"),
        ("run.json", "no scene recorded"),
        write_in_run("run.json", '{"stages": {}}'),
    ),
    Case(
        "run.json naming a scene that is gone",
        ("segment", "{run}"),
        ("scene.toml not found",),
        remove_scene_file("scene.toml"),
    ),
    Case(
        "reconstruct before calibrate",
        ("reconstruct", "{run}"),
        ("reconstructor 'triangulate-kabsch'", "calibration.json: file not found"),
    ),
    Case(
        "replay before plan",
        ("replay", "{run}"),
        ("executor 'pybullet'", "demo1/plan.json: file not found"),
    ),
    Case(
        "calibration.json not JSON",
        ("reconstruct", "{run}"),
        ("calibration.json", "not valid JSON"),
        write_in_run("calibration.json", "calibration"),
    ),
    Case(
        "calibration.json of another shape",
        ("bundle", "{run}"),
        ("bundle_selector 'energy'", "calibration.json"),
        write_in_run("calibration.json", '{"cameras": 3}'),
    ),
    Case(
        "segments.json of another shape",
        ("plan", "{run}"),
        ("planner 'pick-push'",),
        write_in_run("segments.json", "[1, 2]"),
    ),
    Case(
        "poses.csv of other columns",
        ("segment", "{run}"),
        ("segmenter 'hough-plane'", "poses.csv"),
        write_in_run("demo1/poses.csv", "frame,x,y\n0,1,2\n"),
    ),
]

CASES = [*PARAMETER_CASES, *OUTPUT_FOLDER_CASES, *RUN_FOLDER_CASES]


@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_bad_input_is_one_clear_error_and_writes_nothing(
    case: Case, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    write_scene(tmp_path / "scene")
    earlier = write_earlier_run(tmp_path)
    case.setup(tmp_path)
    before = snapshot(earlier)
    fresh = tmp_path / "fresh"
    status, message = run_command(case.words(tmp_path, fresh), capsys)
    assert_one_clear_error(status, message, case)
    assert snapshot(fresh) == {}, "a fresh output folder must stay empty"
    assert snapshot(earlier) == before, "the earlier run must stay byte for byte as it was"
    if "{out}" in case.command:
        into_earlier = tmp_path / "again"
        shutil.copytree(earlier, into_earlier)
        status, message = run_command(case.words(tmp_path, into_earlier), capsys)
        assert_one_clear_error(status, message, case)
        assert snapshot(into_earlier) == before, "an earlier run must stay as it was"
