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
import math
import shutil
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import tomli_w
from scenes import write_scene

from workbench.framework.cli import main

Setup = Callable[[Path], None]
RECIPES = Path(__file__).parents[1] / "sample_data" / "recipes"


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


# ---- Program files (`workbench replay PROGRAM.json`) --------------------------------------

PROGRAM = "{root}/program.json"


def valid_program(root: Path) -> dict[str, Any]:
    """A program for the tiny scene that replay accepts: one transit of two waypoints."""

    def waypoint(t: float) -> dict[str, Any]:
        return {
            "t": t,
            "joints": [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0],
            "gripper": 0.04,
            "phase": "transit",
            "tool": [0.4, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0],
            "object": [0.4, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0],
        }

    operation = {"robot": "left", "kind": "transit", "segment": None, "description": "move"}
    return {
        "schema": "workbench-program/1",
        "scene": str((root / "scene").resolve()),
        "demo": "demo1",
        "reference_robot": "left",
        "robots": ["left"],
        "operations": [operation | {"waypoints": [waypoint(0.0), waypoint(0.5)]}],
    }


Change = Callable[[dict[str, Any]], None]


def write_program(change: Change) -> Setup:
    """A setup writing {root}/program.json: the valid program, changed in place by `change`."""

    def setup(root: Path) -> None:
        data = valid_program(root)
        change(data)
        (root / "program.json").write_text(json.dumps(data), encoding="utf-8")

    return setup


# ---- Scene folders: scene.toml, recordings, robot.csv --------------------------------------

RUN = ("run", "{scene}", "--out", "{out}")
ROBOT_CSV = "calibration/left/robot.csv"


def edit_settings(change: Callable[[dict], object]) -> Setup:
    """A setup that changes the tiny scene's parsed scene.toml with `change` (in place)."""

    def setup(root: Path) -> None:
        file = root / "scene" / "scene.toml"
        settings = tomllib.loads(file.read_text(encoding="utf-8"))
        change(settings)
        file.write_text(tomli_w.dumps(settings), encoding="utf-8")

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


def write_file(relative: str, content: str | bytes | None) -> Setup:
    """A setup that replaces a file or folder of the tiny scene with `content` (None: an empty
    folder)."""

    def setup(root: Path) -> None:
        target = root / "scene" / relative
        if target.is_dir():
            shutil.rmtree(target)
        target.unlink(missing_ok=True)
        if content is None:
            target.mkdir(parents=True)
        elif isinstance(content, bytes):
            target.write_bytes(content)
        else:
            target.write_text(content, encoding="utf-8")

    return setup


def with_urdf(text: str) -> Setup:
    """A setup that gives the robot a URDF of its own, beside scene.toml, holding `text`."""

    def setup(root: Path) -> None:
        (root / "scene" / "arm.urdf").write_text(text, encoding="utf-8")
        edit_settings(lambda s: s["robots"][0].update(urdf="arm.urdf"))(root)

    return setup


def rename(relative: str, new: str) -> Setup:
    """A setup that renames a file or folder of the tiny scene."""
    return lambda root: (root / "scene" / relative).rename(root / "scene" / new)


def frames_of_size(relative: str, size_px: tuple[int, int], count: int) -> Setup:
    """A setup that replaces a PNG-frame video by `count` black frames of `size_px`."""

    def setup(root: Path) -> None:
        folder = root / "scene" / relative
        shutil.rmtree(folder)
        folder.mkdir()
        for index in range(count):
            image = np.zeros((size_px[1], size_px[0], 3), np.uint8)
            cv2.imwrite(str(folder / f"{index:06d}.png"), image)

    return setup


def steps(*setups: Setup) -> Setup:
    """A setup running `setups` in order."""
    return lambda root: [setup(root) for setup in setups] and None


def marker(index: int, **fields: object) -> Callable[[dict], object]:
    """A change of the object's marker `index`."""
    return lambda s: s["object"]["markers"][index].update(fields)


def placement(**fields: object) -> Callable[[dict], object]:
    """A change of the left robot's placement in the cell."""
    return lambda s: s["cell"]["robots"]["left"].update(fields)


SCENE_CASES = [
    Case("empty scene.toml", RUN, ("scene.toml", "'cameras'", "found nothing"),
         write_file("scene.toml", "")),
    Case("scene.toml not UTF-8", RUN, ("scene.toml", "expected UTF-8", "0xe9"),
         write_file("scene.toml", 'name = "caf\xe9"\n'.encode("latin-1"))),
    Case("scene.toml a folder", RUN, ("scene.toml", "expected a file, found a folder"),
         write_file("scene.toml", None)),
    Case("scene.toml syntax", RUN, ("scene.toml", "not valid TOML"),
         write_file("scene.toml", "name = [unclosed\n")),
    Case("misspelt demonstration translation", RUN,
         ("'demonstration'", "['translaton']", "did you mean 'translation'?"),
         edit_settings(lambda s: s.update(demonstration={"translaton": [0.1, 0.0, 0.0]}))),
    Case("misspelt hand markers", RUN, ("'hand.markers'", "'markrs' a misspelling of 'markers'"),
         edit_settings(lambda s: s["hand"].update(markrs=s["hand"].pop("markers")))),
    Case("misspelt section", RUN, ("['hnd']", "at the top level", "did you mean 'hand'?"),
         edit_settings(lambda s: s.update(hnd=s.pop("hand")))),
    Case("misspelt marker colour", RUN, ("'object.markers[1]'", "did you mean 'color'?"),
         edit_settings(lambda s: s["object"]["markers"][1].update(colour=[1, 2, 3]))),
    Case("misspelt joint offsets", RUN, ("'cell.robots.left'", "did you mean 'joint_offsets'?"),
         edit_settings(placement(joint_offset=[0.0] * 7))),
    Case("placement of no robot", RUN, ("'cell.robots'", "['right']", "['left']"),
         edit_settings(lambda s: s["cell"]["robots"].update(right={"base_position": [1, 0, 0]}))),
    Case("plugin table not a table", RUN, ("'plugins'", "a table"),
         edit_settings(lambda s: s.update(plugins=3))),
    Case("fps zero", RUN, ("'cameras.fps'", "positive number, found 0"),
         edit_settings(lambda s: s["cameras"].update(fps=0))),
    Case("fps a string", RUN, ("'cameras.fps'", "found '30'"),
         edit_settings(lambda s: s["cameras"].update(fps="30"))),
    Case("fps a boolean", RUN, ("'cameras.fps'", "found True"),
         edit_settings(lambda s: s["cameras"].update(fps=True))),
    Case("camera names a string", RUN, ("'cameras.names'", "at least 2"),
         edit_settings(lambda s: s["cameras"].update(names="cam0,cam1"))),
    Case("camera name with a slash", RUN, ("'cameras.names[1]'", "plain file name", "'cam/1'"),
         edit_settings(lambda s: s["cameras"].update(names=["cam0", "cam/1"]))),
    Case("marker colour of 4 values", RUN, ("'calibration.marker.color'", "3 integers 0-255"),
         edit_settings(lambda s: s["calibration"]["marker"].update(color=[255, 0, 255, 0]))),
    Case("object size zero", RUN, ("'object.size'", "positive extents"),
         edit_settings(lambda s: s["object"].update(size=[0.05, 0.0, 0.05]))),
    Case("duplicated marker names", RUN, ("'object.markers'", "unique names", "['red']"),
         edit_settings(marker(1, name="red"))),
    Case("hand marker named as an object marker", RUN, ("'hand.markers'", "['red']"),
         edit_settings(lambda s: s["hand"]["markers"][0].update(name="red"))),
    Case("object markers on one line", RUN, ("'object.markers'", "not all on one line"),
         edit_settings(lambda s: [marker(i, position=[0.01 * i, 0.0, 0.0])(s) for i in range(4)])),
    Case("two markers of one colour", RUN, ("'object.markers[3].color'", "the colour of 'red'"),
         edit_settings(marker(3, color=[230, 40, 40]))),
    Case("a hand marker of an object marker's colour", RUN,
         ("'hand.markers[0].color'", "the colour of 'green'"),
         edit_settings(lambda s: s["hand"]["markers"][0].update(color=[40, 200, 60]))),
    Case("marker position in millimetres", RUN, ("'object.markers[1].position'", "on or near"),
         edit_settings(marker(1, position=[25.0, 15.0, 0.0]))),
    Case("marker position not a number", RUN, ("'object.markers[0].position'", "3 numbers"),
         edit_settings(marker(0, position=[float("nan"), 0.0, 0.0]))),
    Case("no robots", RUN, ("'robots'", "at least 1 tables", "found []"),
         edit_settings(lambda s: s.update(robots=[]))),
    Case("reference robot not a robot", RUN, ("'calibration.reference_robot'", "['left']"),
         edit_settings(lambda s: s["calibration"].update(reference_robot="right"))),
    Case("robot name leaving its folder", RUN, ("'robots[0].name'", "plain file name", "'../x'"),
         edit_settings(lambda s: s["robots"][0].update(name="../x"))),
    Case("URDF an absolute path", RUN, ("'robots[0].urdf'", "no absolute path", "/etc/passwd"),
         edit_settings(lambda s: s["robots"][0].update(urdf="/etc/passwd"))),
    Case("URDF out of the scene folder", RUN, ("'robots[0].urdf'", "'..'"),
         edit_settings(lambda s: s["robots"][0].update(urdf="../scene/../../x.urdf"))),
    Case("URDF not XML", RUN, ("'robots[0].urdf'", "arm.urdf is not XML"), with_urdf("hello")),
    Case("URDF of another XML", RUN, ("'robots[0].urdf'", "<html>, not <robot>"),
         with_urdf("<html><body/></html>")),
    Case("URDF without links", RUN, ("'robots[0].urdf'", "without any <link>"),
         with_urdf('<robot name="arm"/>')),
    Case("URDF joint without links", RUN, ("'robots[0].urdf'", "joint 'j'"),
         with_urdf('<robot name="arm"><link name="a"/><joint name="j" type="revolute"/></robot>')),
    Case("2 joint offsets on a 7-joint arm", RUN,
         ("'cell.robots.left.joint_offsets'", "7 angles", "found [0.1, 0.2]"),
         edit_settings(placement(joint_offsets=[0.1, 0.2]))),
    Case("home of 6 joints", RUN, ("'cell.robots.left.home'", "7 angles"),
         edit_settings(placement(home=[0.0] * 6))),
    Case("marker link not in the URDF", RUN, ("'calibration.marker.link'", "panda_hand"),
         edit_settings(lambda s: s["calibration"]["marker"].update(link="hand"))),
]  # fmt: skip

RECORDING_CASES = [
    Case("videos of other camera names", RUN,
         ("demonstrations/demo1", "no video for camera 'cam0'", "found ['cam1', 'camA']"),
         rename("demonstrations/demo1/cam0", "demonstrations/demo1/camA")),
    Case("another resolution than calibration", RUN,
         ("demonstrations/demo1/cam0", "32x24 px", "found 16x12 px"),
         frames_of_size("demonstrations/demo1/cam0", (16, 12), 5)),
    Case("frames of two sizes", RUN, ("000002.png", "every frame of a video has one size"),
         lambda root: cv2.imwrite(
             str(root / "scene/demonstrations/demo1/cam1/000002.png"), np.zeros((5, 5, 3))
         )),
    Case("a recording without frames", RUN, ("demonstrations/demo1/cam0", "found none"),
         write_file("demonstrations/demo1/cam0", None)),
    Case("cameras of one recording differ in frame count", RUN,
         ("demonstrations/demo1", "same frame count"),
         frames_of_size("demonstrations/demo1/cam1", (32, 24), 7)),
    Case("an empty video file", RUN, ("demonstrations/demo1/cam0.mp4", "cannot open"),
         steps(write_file("demonstrations/demo1/cam0", None),
               rename("demonstrations/demo1/cam0", "demonstrations/demo1/cam0.mp4"),
               write_file("demonstrations/demo1/cam0.mp4", b""))),
    Case("two videos of one camera", RUN,
         ("demonstrations/demo1", "one video for camera 'cam0'", "['cam0', 'cam0.mp4']"),
         write_file("demonstrations/demo1/cam0.mp4", b"")),
    Case("a frame that is not a PNG", RUN, ("000001.png", "not a readable PNG"),
         write_file("calibration/left/cam0/000001.png", "text")),
    Case("calibration folder misnamed", RUN, ("calibration/left", "found ['Left']"),
         rename("calibration/left", "calibration/Left")),
    Case("no demonstrations", RUN, ("demonstrations", "at least one demonstration"),
         write_file("demonstrations", None)),
]  # fmt: skip

ROBOT_CSV_CASES = [
    Case("robot.csv in millimetres", RUN, ("robot.csv", "line 2", "in metres", "millimetres?"),
         write_file(ROBOT_CSV, "frame,x,y,z\n1,400,0,200\n3,500,100,250\n")),
    Case("robot.csv beyond reach", RUN, ("robot.csv", "line 3", "within the robot's reach"),
         write_file(ROBOT_CSV, "frame,x,y,z\n1,0.4,0,0.2\n3,4.0,0,2.0\n")),
    Case("robot.csv not UTF-8", RUN, ("robot.csv", "expected UTF-8"),
         write_file(ROBOT_CSV, "frame,x,y,z\n1,0.4,0,0.2\xb5\n".encode("latin-1"))),
    Case("robot.csv a folder", RUN, ("robot.csv", "expected a file, found a folder"),
         write_file(ROBOT_CSV, None)),
    Case("robot.csv missing", RUN, ("robot.csv", "file not found"),
         lambda root: (root / "scene" / ROBOT_CSV).unlink()),
    Case("robot.csv header", RUN, ("robot.csv", "expected the header 'frame,x,y,z'"),
         write_file(ROBOT_CSV, "frame;x;y;z\n1;0.4;0;0.2\n")),
    Case("robot.csv frames out of order", RUN, ("robot.csv", "line 3", "must increase"),
         write_file(ROBOT_CSV, "frame,x,y,z\n3,0.4,0,0.2\n1,0.5,0,0.2\n")),
    Case("robot.csv frame past the video", RUN, ("robot.csv", "0..3"),
         write_file(ROBOT_CSV, "frame,x,y,z\n1,0.4,0,0.2\n4,0.5,0,0.2\n")),
    Case("robot.csv not finite", RUN, ("robot.csv", "finite x, y, z"),
         write_file(ROBOT_CSV, "frame,x,y,z\n1,0.4,nan,0.2\n")),
    Case("robot.csv without rows", RUN, ("robot.csv", "at least one rest frame"),
         write_file(ROBOT_CSV, "frame,x,y,z\n")),
]  # fmt: skip


def write_program_bytes(content: bytes) -> Setup:
    """A setup writing `content` as {root}/program.json."""
    return lambda root: (root / "program.json").write_bytes(content)


def waypoint_set(index: int, key: str, value: Any) -> Change:
    """Set `key` of the first operation's waypoint `index` to `value`."""
    return lambda data: data["operations"][0]["waypoints"][index].update({key: value})


def joint_set(index: int, joint: int, value: Any) -> Change:
    """Set joint `joint` of the first operation's waypoint `index` to `value`."""
    return lambda data: data["operations"][0]["waypoints"][index]["joints"].__setitem__(
        joint, value
    )


def last_value_dropped(key: str, *indices: int) -> Change:
    """Drop the last value of `key` in the first operation's waypoints `indices`."""

    def change(data: dict[str, Any]) -> None:
        for index in indices:
            data["operations"][0]["waypoints"][index][key].pop()

    return change


PROGRAM_CASES = [
    Case(
        "program an empty list",
        ("replay", PROGRAM),
        ("program.json", "expected a JSON object", "found a list of 0"),
        write_program_bytes(b"[]"),
    ),
    Case(
        "program an empty object",
        ("replay", PROGRAM),
        ("program.json", "field 'schema'", "missing"),
        write_program_bytes(b"{}"),
    ),
    Case(
        "program with only an empty operations list",
        ("replay", PROGRAM),
        ("program.json", "field 'schema'", "missing"),
        write_program_bytes(b'{"operations": []}'),
    ),
    Case(
        "program with no operation",
        ("replay", PROGRAM),
        ("program.json", "field 'operations'", "a non-empty list", "found a list of 0"),
        write_program(lambda data: data.update(operations=[])),
    ),
    Case(
        "program of another schema version",
        ("replay", PROGRAM),
        ("field 'schema'", "'workbench-program/1'", '"workbench-program/2"'),
        write_program(lambda data: data.update(schema="workbench-program/2")),
    ),
    Case(
        "program joint NaN",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[1].joints[3]'", "a finite number", "NaN"),
        write_program(joint_set(1, 3, math.nan)),
    ),
    Case(
        "program joint a string",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[0].joints[2]'", "a finite number", '"abc"'),
        write_program(joint_set(0, 2, "abc")),
    ),
    Case(
        "program joint 4 rad beyond its limit",
        ("replay", PROGRAM),
        (
            "field 'operations[0].waypoints[1].joints[3]'",
            "panda_joint4",
            "[-3.1416, 0.0000] rad",
            "found 4.0",
        ),
        write_program(joint_set(1, 3, 4.0)),
    ),
    Case(
        "program with too few joints for the robot",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[0].joints'", "7 angles", "panda.urdf"),
        write_program(last_value_dropped("joints", 0, 1)),
    ),
    Case(
        "program waypoints of different joint counts",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[1].joints'", "a list of 7 values", "found a list of 6"),
        write_program(last_value_dropped("joints", 1)),
    ),
    Case(
        "program with no waypoint",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints'", "a non-empty list"),
        write_program(lambda data: data["operations"][0].update(waypoints=[])),
    ),
    Case(
        "program time going back",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[1].t'", "at least 0", "found -1.0"),
        write_program(waypoint_set(1, "t", -1.0)),
    ),
    Case(
        "program tool pose of six values",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[0].tool'", "a list of 7 values"),
        write_program(last_value_dropped("tool", 0)),
    ),
    Case(
        "program gripper a boolean",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[0].gripper'", "a finite number", "true"),
        write_program(waypoint_set(0, "gripper", True)),
    ),
    Case(
        "program robot not in the scene",
        ("replay", PROGRAM),
        ("field 'robots[1]'", "a robot of", "left", '"ghost"'),
        write_program(lambda data: data.update(robots=["left", "ghost"])),
    ),
    Case(
        "program operation of a robot not in its robots",
        ("replay", PROGRAM),
        ("field 'operations[0].robot'", "one of the robots ['left']", '"ghost"'),
        write_program(lambda data: data["operations"][0].update(robot="ghost")),
    ),
    Case(
        "program demonstration not in the scene",
        ("replay", PROGRAM),
        ("field 'demo'", "a demonstration of", "demo1", '"demo9"'),
        write_program(lambda data: data.update(demo="demo9")),
    ),
    Case(
        "program scene missing",
        ("replay", PROGRAM),
        ("field 'scene'", "holding scene.toml", "nosuch"),
        write_program(lambda data: data.update(scene=data["scene"] + "/nosuch")),
    ),
    Case(
        "program not JSON",
        ("replay", PROGRAM),
        ("program.json", "not valid JSON"),
        write_program_bytes(b'{"schema": '),
    ),
    Case(
        "program not UTF-8",
        ("replay", PROGRAM),
        ("program.json", "expected UTF-8 text"),
        write_program_bytes(b'{"schema": "\xff\xfe"}'),
    ),
    Case(
        "program a folder",
        ("replay", PROGRAM),
        ("program.json", "expected a file, found a folder"),
        lambda root: (root / "program.json").mkdir(),
    ),
    Case(
        "program file missing",
        ("replay", "{root}/nosuch.json"),
        ("nosuch.json", "file not found"),
    ),
]


# ---- Run folders (`workbench report RUN`) --------------------------------------------------


def write_run_record(content: bytes) -> Setup:
    """A setup replacing the earlier run's run.json with `content`."""
    return lambda root: (root / "run" / "run.json").write_bytes(content)


def run_record_folder(root: Path) -> None:
    """The earlier run's run.json replaced by a folder of that name."""
    (root / "run" / "run.json").unlink()
    (root / "run" / "run.json").mkdir()


REPORT_CASES = [
    Case(
        "report of a scene folder",
        ("report", "{scene}"),
        ("scene: not a run folder (no run.json)", "workbench run SCENE --out"),
    ),
    Case("report of no folder", ("report", "{root}/nosuch"), ("nosuch", "found nothing there")),
    Case("report of a file", ("report", "{scene}/scene.toml"), ("scene.toml", "found a file")),
    Case(
        "report with run.json not JSON",
        ("report", "{run}"),
        ("run.json", "not valid JSON"),
        write_run_record(b'{"scene": '),
    ),
    Case(
        "report with run.json not UTF-8",
        ("report", "{run}"),
        ("run.json", "expected UTF-8 text"),
        write_run_record(b'{"scene": "\xff"}'),
    ),
    Case(
        "report with run.json a list",
        ("report", "{run}"),
        ("run.json", 'expected a JSON object with "scene" and "stages"'),
        write_run_record(b"[]"),
    ),
    Case(
        "report with run.json stages not an object",
        ("report", "{run}"),
        ("run.json", 'expected a JSON object with "scene" and "stages"'),
        write_run_record(b'{"scene": "x", "stages": []}'),
    ),
    Case(
        "report with a stage of run.json not an object",
        ("report", "{run}"),
        ("run.json, field 'stages.tracker'", "an object with the implementation's name"),
        write_run_record(b'{"scene": "x", "stages": {"tracker": "kalman-blob"}}'),
    ),
    Case(
        "report with run.json a folder",
        ("report", "{run}"),
        ("not a run folder (no run.json)",),
        run_record_folder,
    ),
    Case(
        "report compared with a folder that is no run",
        ("report", "{run}", "--compare", "{scene}"),
        ("scene: not a run folder (no run.json)",),
    ),
]

CASES = [
    *PARAMETER_CASES,
    *OUTPUT_FOLDER_CASES,
    *RUN_FOLDER_CASES,
    *SCENE_CASES,
    *RECORDING_CASES,
    *ROBOT_CSV_CASES,
    *PROGRAM_CASES,
    *REPORT_CASES,
]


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
