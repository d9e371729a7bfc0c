"""Bad parameters and stage choices, output folders and run folders."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np

from bad_input.case import RECIPES, Case, Setup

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
        ("gate_sigma", "expects a float > 0, found 'abc'"),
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
    Case(
        "parameter below its range",
        run_with("--set", "tracker.gate_sigma=-1"),
        ("gate_sigma", "expects a float > 0, found -1.0"),
    ),
    Case(
        "parameter above its range",
        run_with("--set", "executor.feedback_gain=2"),
        ("feedback_gain", "expects a float >= 0 and <= 1, found 2.0"),
    ),
    Case(
        "config parameter out of its range",
        run_with(*CONFIG),
        ("min_markers", "expects an integer >= 3, found 2"),
        write_config("[reconstructor.parameters]\nmin_markers = 2\n"),
    ),
    Case(
        "parameter not among its choices",
        run_with("--set", "executor.feedback_sensing=eyes"),
        ("feedback_sensing", "expects one of ['vision', 'exact'], found 'eyes'"),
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
        ("expected a file, found a folder",),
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
        ("cannot write in /sys",),
    ),
    Case(
        "a simulated scene under a file",
        ("simulate", "{root}/recipe.toml", "{scene}/scene.toml/new"),
        ("cannot make the scene folder", "scene.toml is a file"),
        lambda root: shutil.copy(RECIPES / "push_pick_push.toml", root / "recipe.toml"),
    ),
    Case(
        "a simulated scene where nothing can be written",
        ("simulate", "{root}/recipe.toml", "/sys/new-scene"),
        ("cannot write in /sys",),
        lambda root: shutil.copy(RECIPES / "push_pick_push.toml", root / "recipe.toml"),
    ),
    Case(
        "a simulated scene over an existing folder",
        ("simulate", "{root}/recipe.toml", "{run}"),
        ("already exists",),
        lambda root: shutil.copy(RECIPES / "push_pick_push.toml", root / "recipe.toml"),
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
        ("reconstruct", "{run}"),
        ("reconstructor 'triangulate-kabsch'", "calibration.json"),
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


# ---- Stage failures: what a stage finds in its input, and plugins' outputs ----------------

SHORT_SCENE = Path(__file__).parents[1] / "fixtures" / "scenes" / "short_push"


def short_scene(*changes: Setup) -> Setup:
    """A setup putting the short rendered scene in place of the tiny one, then `changes`."""

    def setup(root: Path) -> None:
        shutil.rmtree(root / "scene")
        shutil.copytree(SHORT_SCENE, root / "scene")
        for change in changes:
            change(root)

    return setup


def first_grid_points(count: int) -> Setup:
    """Keep the first `count` grid points of robot.csv (the short scene rests 3 frames at
    each)."""

    def setup(root: Path) -> None:
        path = root / "scene" / "calibration" / "left" / "robot.csv"
        lines = path.read_text(encoding="utf-8").splitlines()
        path.write_text("\n".join(lines[: 3 * count + 1]) + "\n", encoding="utf-8")

    return setup


def black_video(relative: str) -> Setup:
    """Replace a video by one as long and as large, all black."""

    def setup(root: Path) -> None:
        path = root / "scene" / relative
        video = cv2.VideoCapture(str(path))
        count, size = (
            int(video.get(cv2.CAP_PROP_FRAME_COUNT)),
            (
                int(video.get(cv2.CAP_PROP_FRAME_WIDTH)),
                int(video.get(cv2.CAP_PROP_FRAME_HEIGHT)),
            ),
        )
        video.release()
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 15.0, size)
        for _ in range(count):
            writer.write(np.zeros((size[1], size[0], 3), np.uint8))
        writer.release()

    return setup


STAGE_FAILURE_CASES = [
    Case(
        "no valid pose to segment",
        ("segment", "{run}"),
        ("segmenter 'hough-plane', demonstration 'demo1'", "poses.csv", "no valid pose"),
    ),
    Case(
        "no marker in any frame",
        ("run", "{scene}", "--out", "{out}"),
        ("tracker 'kalman-blob', demonstration 'demo1'", "never found"),
    ),
    Case(
        "five grid points",
        ("run", "{scene}", "--out", "{out}"),
        ("calibrator 'dlt'", "robot 'left'", "expected at least 6 points, found 5"),
        short_scene(first_grid_points(5)),
    ),
    Case(
        "one camera all black",
        ("run", "{scene}", "--out", "{out}"),
        ("tracker 'kalman-blob', demonstration 'demo'", "camera 'cam1'"),
        short_scene(black_video("demonstrations/demo/cam1.mp4")),
    ),
]
