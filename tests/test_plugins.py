"""Plugins: third-party distributions come in through entry points; broken ones are named."""

from __future__ import annotations

import dataclasses
import inspect
import itertools
import json
import os
import re
import shutil
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from paths_synthetic import SIZE_M, demo_path

from workbench.errors import (
    PluginError,
    StageNotInstalledError,
    UnknownImplementationError,
    WorkbenchError,
)
from workbench.framework import hookspecs
from workbench.framework.hookspecs import HOOK_API_VERSION, hookimpl
from workbench.framework.pipeline import Pipeline, StageChoice
from workbench.framework.plugins import PluginManager, PluginWarning
from workbench.framework.runfolder import RunFolder
from workbench.framework.stages import Parameter, StageImplementation, no_progress
from workbench.framework.table import DEMO, ENTRIES, ROBOT, STAGE_TABLE, STAGES
from workbench.grading.replay import graded_against_truth, world_of
from workbench.grading.truth import load_true_poses
from workbench.model import Plan, PosePath, ReplayResult
from workbench.scene import load_scene

FIXTURES = Path(__file__).parent / "fixtures" / "plugins"
THIRD_PARTY = Path(__file__).parent / "fixtures" / "third_party"
ROOT = Path(__file__).parents[1]
SAMPLE_SCENE = ROOT / "sample_data" / "push_pick_push"
INSTALLED = PluginManager.discover()


@pytest.fixture(scope="session")
def plugin_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder where the two fixture plugin distributions are pip-installed."""
    sources = tmp_path_factory.mktemp("plugin-sources")
    site = tmp_path_factory.mktemp("plugin-site")
    for name in ("centre_tracker", "broken_plugin"):
        shutil.copytree(FIXTURES / name, sources / name)
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--target",
            str(site),
            str(sources / "centre_tracker"),
            str(sources / "broken_plugin"),
        ],
        check=True,
        capture_output=True,
    )
    return site


def workbench(site: Path, *arguments: str, timeout_s: float = 120) -> subprocess.CompletedProcess:
    """Run the workbench command with the fixture plugins of `site` on the path."""
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run(
        [sys.executable, "-m", "workbench.framework.cli", *arguments],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


@pytest.fixture
def out(tmp_path: Path) -> Path:
    """A run folder still to be made."""
    return tmp_path / "run"


def workbench_on(
    site: Path, command: str, scene: Path, out: Path, *arguments: str
) -> subprocess.CompletedProcess:
    """`workbench COMMAND SCENE --out OUT ARGUMENTS...` with the plugins of `site`."""
    return workbench(site, command, str(scene), "--out", str(out), *arguments)


def test_plugins_lists_a_third_party_plugin_and_names_the_broken_one(plugin_site: Path) -> None:
    result = workbench(plugin_site, "plugins")
    assert result.returncode == 0, result.stderr
    assert "centre-tracker (workbench-centre-tracker 0.3.1)" in result.stdout
    assert "tracker" in result.stdout and "centre" in result.stdout
    assert "plugin 'broken' from workbench-broken-plugin failed to load" in result.stderr
    assert "a_module_that_is_not_installed" in result.stderr
    assert "Traceback" not in result.stderr


def test_run_uses_the_chosen_third_party_tracker_and_refuses_its_useless_output(
    plugin_site: Path, scene_dir: Path, out: Path
) -> None:
    """docs/plugins.md's example puts every marker at the image centre, shifted by its
    parameter: the run uses it, and stops at its output in one sentence naming it."""
    result = workbench_on(
        plugin_site,
        "run",
        scene_dir,
        out,
        "--tracker",
        "centre",
        "--set",
        "tracker.offset_px=2.5",
    )
    width, height = 32, 24
    centre = f"({(width - 1) / 2 + 2.5:.1f}, {(height - 1) / 2:.1f})"
    assert result.returncode == 2
    assert (
        "workbench: error: tracker 'centre', demonstration 'demo1': every marker it found in "
        f"camera 'cam0' is at one pixel in every frame (e.g. {centre} in frame 0)"
    ) in result.stderr
    assert result.stderr.count("workbench: error: ") == 1 and "Traceback" not in result.stderr
    assert "plugin 'broken'" in result.stderr  # the broken plugin is named, the others run
    attempt = out.with_name(out.name + ".failed")
    assert f"{out} was left as it was; this attempt is in {attempt}" in result.stderr
    assert not out.exists()
    record = json.loads((attempt / "run.json").read_text())
    assert record["scene"] == str(scene_dir.resolve()) and record["stages"] == {}
    assert not (attempt / "demo1" / "tracks.npz").exists()  # refused output is never saved


def test_stage_command_runs_the_tracker_alone_and_refuses_its_useless_output(
    plugin_site: Path, scene_dir: Path, out: Path
) -> None:
    result = workbench_on(plugin_site, "track", scene_dir, out, "--tracker", "centre")
    assert result.returncode == 2
    assert "tracker 'centre', demonstration 'demo1': every marker it found" in result.stderr
    assert not out.exists()


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--tracker", "nope"], "unknown tracker 'nope'; valid names: kalman-blob, centre"),
        (
            ["--tracker", "centre", "--set", "tracker.nope=1"],
            "unknown parameter ['nope'] for 'centre'; valid: offset_px",
        ),
        (
            ["--tracker", "centre", "--set", "tracker.offset_px=far"],
            "parameter 'offset_px' expects a float, found 'far'",
        ),
    ],
)
def test_bad_choices_fail_clearly(
    plugin_site: Path, scene_dir: Path, out: Path, arguments: list[str], message: str
) -> None:
    result = workbench_on(plugin_site, "track", scene_dir, out, *arguments)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr
    assert not (out / "demo1").exists()


def _plugin(**hooks) -> types.ModuleType:
    module = types.ModuleType("fake_plugin")
    module.WORKBENCH_HOOK_API = HOOK_API_VERSION
    for name, function in hooks.items():
        setattr(module, name, hookimpl(function))
    return module


def _trackers(*names: str):
    return lambda: [StageImplementation(name, dict, f"tracker {name}") for name in names]


def test_duplicate_names_keep_the_first_and_warn_naming_the_second() -> None:
    manager = PluginManager()
    manager.register(_plugin(workbench_trackers=_trackers("blob")), "first", "dist-a", "1")
    manager.register(
        _plugin(workbench_trackers=_trackers("blob", "other")), "second", "dist-b", "2"
    )
    with pytest.warns(PluginWarning, match="'second' from dist-b registers the tracker 'blob'"):
        available = manager.implementations("tracker")
    assert list(available) == ["blob", "other"]
    assert available["blob"].description == "tracker blob"
    assert manager.plugins[1].provides == {"tracker": ["other"]}


def test_incompatible_hook_api_is_refused() -> None:
    module = _plugin(workbench_trackers=_trackers("blob"))
    module.WORKBENCH_HOOK_API = HOOK_API_VERSION + 1
    manager = PluginManager()
    with pytest.warns(PluginWarning, match="declares WORKBENCH_HOOK_API = 2.*refused"):
        assert not manager.register(module, "future", "dist-f", "9")
    assert manager.implementations("tracker") == {}


def test_misspelt_hook_is_refused() -> None:
    manager = PluginManager()
    with pytest.warns(PluginWarning, match="plugin 'typo' from dist-t is invalid"):
        assert not manager.register(
            _plugin(workbench_trakers=_trackers("x")), "typo", "dist-t", "1"
        )
    assert manager.plugins == []


def test_a_failing_registration_hook_spares_the_others() -> None:
    def explode():
        raise RuntimeError("boom")

    manager = PluginManager()
    manager.register(_plugin(workbench_trackers=explode), "bad", "dist-bad", "1")
    manager.register(_plugin(workbench_trackers=_trackers("good")), "ok", "dist-ok", "1")
    with pytest.warns(PluginWarning, match=r"'bad' from dist-bad failed in workbench_trackers\(\)"):
        assert list(manager.implementations("tracker")) == ["good"]


def test_a_registration_hook_returning_the_wrong_type_is_ignored() -> None:
    manager = PluginManager()
    manager.register(_plugin(workbench_trackers=lambda: ["kalman"]), "odd", "dist-odd", "1")
    with pytest.warns(PluginWarning, match="returned str.*expected StageImplementation"):
        assert manager.implementations("tracker") == {}


def test_choice_by_name_and_default() -> None:
    manager = PluginManager()
    manager.register(_plugin(workbench_trackers=_trackers("mine", "kalman-blob")), "p", "d", "1")
    assert manager.get("tracker").name == "kalman-blob"
    assert manager.get("tracker", "mine").name == "mine"
    with pytest.raises(UnknownImplementationError, match="valid names: mine, kalman-blob"):
        manager.get("tracker", "theirs")
    with pytest.raises(StageNotInstalledError, match="no implementation of stage 'segmenter'"):
        manager.get("segmenter")


def test_parameters_resolve_with_defaults_and_types() -> None:
    implementation = StageImplementation(
        "t",
        dict,
        "d",
        (
            Parameter("gate", 3.0, "px", ""),
            Parameter("refine", True, "", ""),
            Parameter("window", 40, "px", ""),
        ),
    )
    assert implementation.create({"gate": "4.5", "refine": "false"}) == {
        "gate": 4.5,
        "refine": False,
        "window": 40,
    }
    with pytest.raises(ValueError, match="expects true or false"):
        implementation.resolve_parameters({"refine": "maybe"})
    with pytest.raises(ValueError, match="expects an integer"):
        implementation.resolve_parameters({"window": "4.5"})
    with pytest.raises(ValueError, match="'gate' expects a float, found True"):
        implementation.resolve_parameters({"gate": True})
    assert implementation.resolve_parameters({"gate": 2})["gate"] == 2.0


def test_a_string_parameter_with_choices_takes_only_those() -> None:
    mode = Parameter("mode", "exact", "", "", choices=("vision", "exact"))
    assert mode.parse("vision") == "vision"
    with pytest.raises(
        ValueError, match=r"'mode' expects one of \['vision', 'exact'\], found 'eyes'"
    ):
        mode.check("eyes")


def test_a_declared_range_and_finiteness_are_checked() -> None:
    gate = Parameter("gate", 3.0, "px", "", low=0.5, high=10)
    assert gate.check(0.5) == 0.5 and gate.parse("10") == 10.0
    for value in (0.4, 10.5, float("nan")):
        with pytest.raises(ValueError, match=r"'gate' expects a float >= 0.5 and <= 10"):
            gate.check(value)
    speed = Parameter("speed", 1.0, "m/s", "", above=0)
    with pytest.raises(ValueError, match=r"'speed' expects a float > 0, found 0"):
        speed.check(0)
    with pytest.raises(ValueError, match="expects a float, found inf"):
        Parameter("any", 1.0, "", "").parse("inf")


def test_a_video_plugin_comes_before_the_builtin_reader(tmp_path: Path) -> None:
    sentinel = object()
    manager = PluginManager()
    manager.register(_plugin(workbench_open_video=lambda path: sentinel), "cam", "dist-cam", "1")
    assert manager.open_video(tmp_path / "camera://0") is sentinel
    assert PluginManager().open_video(tmp_path / "nothing.txt") is None


@pytest.mark.parametrize(
    ("hook", "stage"),
    [
        ("workbench_trackers", "tracker"),
        ("workbench_calibrators", "calibrator"),
        ("workbench_reconstructors", "reconstructor"),
        ("workbench_segmenters", "segmenter"),
        ("workbench_bundle_selectors", "bundle_selector"),
        ("workbench_planners", "planner"),
        ("workbench_executors", "executor"),
    ],
)
def test_each_registration_hook_provides_its_stage(hook: str, stage: str) -> None:
    manager = PluginManager()
    manager.register(_plugin(**{hook: _trackers("one", "two")}), "p", "dist-p", "1")
    assert list(manager.implementations(stage)) == ["one", "two"]
    assert manager.describe()[0].provides == {stage: ["one", "two"]}
    others = [other for other in STAGES if other != stage]
    assert all(manager.implementations(other) == {} for other in others)


def test_every_hook_has_a_stage_and_is_documented() -> None:
    hooks = sorted(name for name in dir(hookspecs) if name.startswith("workbench_"))
    stage_hooks = sorted(f"workbench_{stage}s" for stage in STAGES)
    assert sorted(set(hooks) - {"workbench_open_video"}) == stage_hooks
    documentation = (ROOT / "docs" / "plugins.md").read_text()
    tests = "".join(path.read_text() for path in Path(__file__).parent.glob("test_*.py"))
    for hook in hooks:
        assert f"`{hook}" in documentation, f"{hook} is missing from docs/plugins.md"
        assert hook in tests, f"{hook} has no test"


def test_an_implementation_asking_for_an_input_its_stage_does_not_offer_is_refused() -> None:
    def segmenters():
        return [StageImplementation("greedy", dict, "d", inputs=("markers",))]

    manager = PluginManager()
    manager.register(_plugin(workbench_segmenters=segmenters), "p", "dist-p", "1")
    with pytest.raises(PluginError, match=r"asks for the inputs \['markers'\].*offers: none"):
        Pipeline(manager, {"segmenter": StageChoice("greedy")})  # refused before any stage runs


INSTALLED_IMPLEMENTATIONS = [
    (entry.name, name) for entry in STAGE_TABLE for name in INSTALLED.implementations(entry.name)
]


@pytest.mark.parametrize(("stage", "name"), INSTALLED_IMPLEMENTATIONS)
def test_every_installed_implementation_builds_with_its_defaults_and_takes_its_inputs(
    stage: str, name: str
) -> None:
    """The contract every implementation keeps (the hook's docstring): its object has the
    stage's method, which takes the extra inputs declared, all of them offered by the stage."""
    entry, implementation = ENTRIES[stage], INSTALLED.get(stage, name)
    assert set(implementation.inputs) <= set(entry.extra_inputs)
    for parameter in implementation.parameters:
        assert parameter.description and isinstance(parameter.default, bool | int | float | str)
    method = getattr(implementation.create(), entry.method)
    accepted = inspect.signature(method).parameters
    assert all(extra in accepted for extra in implementation.inputs)


@pytest.mark.parametrize("name", list(INSTALLED.implementations("tracker")))
def test_every_tracker_tracks_each_marker_in_each_camera_and_frame(name: str) -> None:
    scene = load_scene(SAMPLE_SCENE)
    markers = [*scene.object.markers, *scene.hand_markers]
    recording = scene.demonstrations["demo"]
    tracker = INSTALLED.get("tracker", name).create()
    tracks = tracker.track(recording.videos, markers, scene.fps, no_progress)
    shape = (len(scene.camera_names), len(markers), recording.frame_count)
    assert tracks.pixels_px.shape == (*shape, 2) and tracks.visible.shape == shape
    assert tracks.marker_names == [marker.name for marker in markers]
    assert tracks.visible.mean() > 0.5


@pytest.mark.parametrize("name", list(INSTALLED.implementations("tracker")))
def test_every_tracker_refuses_markers_it_never_sees(name: str, scene_dir: Path) -> None:
    """The tiny scene's frames are noise: no marker, a clear error."""
    scene = load_scene(scene_dir)
    tracker = INSTALLED.get("tracker", name).create()
    with pytest.raises(WorkbenchError):
        tracker.track(scene.demonstrations["demo1"].videos, scene.object.markers, 15.0, no_progress)


@pytest.mark.parametrize("name", list(INSTALLED.implementations("calibrator")))
def test_every_calibrator_refuses_a_grid_it_cannot_see(name: str, scene_dir: Path) -> None:
    """The tiny scene's calibration frames are noise: no marker, a clear error."""
    calibrator = INSTALLED.get("calibrator", name).create()
    with pytest.raises(WorkbenchError):
        calibrator.calibrate(load_scene(scene_dir), no_progress)


@pytest.mark.parametrize("name", list(INSTALLED.implementations("segmenter")))
def test_every_segmenter_covers_the_path_in_order(name: str) -> None:
    poses = demo_path().poses
    found = INSTALLED.get("segmenter", name).create().segment(poses, SIZE_M, no_progress)
    bounds = [(segment.start, segment.end) for segment in found.segments]
    assert bounds[0][0] == 0 and bounds[-1][1] == len(poses.frames) - 1
    assert all(end + 1 == start for (_, end), (start, _) in itertools.pairwise(bounds))
    assert found.support_planes.shape[1:] == (4,)


def _partial_truth_scene(root: Path) -> Path:
    """The sample scene with a partial truth/: no visibility.csv, labels or markers."""
    root.mkdir()
    shutil.copy(SAMPLE_SCENE / "scene.toml", root / "scene.toml")
    for folder in ("calibration", "demonstrations"):
        (root / folder).symlink_to(SAMPLE_SCENE / folder)
    (root / "truth" / "demo").mkdir(parents=True)
    shutil.copy(SAMPLE_SCENE / "truth" / "demo" / "poses.csv", root / "truth" / "demo")
    return root


@pytest.fixture(scope="module")
def third_party_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """`workbench run` with the fixture third-party calibrator and planner (an entry point in
    a dist-info on the path), on the sample scene with a partial truth/; made once."""
    base = tmp_path_factory.mktemp("third-party")
    scene, out = _partial_truth_scene(base / "scene"), base / "run"
    arguments = ["run", str(scene), "--out", str(out)]
    arguments += ["--calibrator", "median-grid", "--planner", "carry-to-goal"]
    result = workbench(THIRD_PARTY, *arguments, timeout_s=1200)
    assert result.returncode == 0, result.stderr
    return out, result.stdout


def test_plugins_lists_the_third_party_calibrator_and_planner() -> None:
    result = workbench(THIRD_PARTY, "plugins")
    assert result.returncode == 0, result.stderr
    assert "median-grid (workbench-third-party 0.2.0)" in result.stdout
    assert "carry-to-goal (workbench-third-party 0.2.0)" in result.stdout


def test_a_third_party_calibrator_and_planner_run_end_to_end(third_party_run) -> None:
    out, summary = third_party_run
    calibrator = next(line for line in summary.splitlines() if "median-grid" in line)
    assert re.search(r"reprojection 0\.\d\d-0\.\d\d px, leave-one-out not measured", calibrator)
    planner = next(line for line in summary.splitlines() if "carry-to-goal" in line)
    assert "demo: pick_place (left), transit (left)" in planner and "the bundle's choice" in planner
    executor = next(line for line in summary.splitlines() if line.strip().startswith("executor"))
    assert "from the true goal" in executor
    assert (out / "report" / "index.html").is_file()
    record = json.loads((out / "run.json").read_text())
    quality = record["stages"]["calibrator"]["figures"]
    assert quality["extras"]["grid_points"] == 27 and quality["leave_one_out_rms_mm"] is None
    plan = Plan.load(out / "demo" / "plan.json")
    assert "the bundle's choice: demo" in plan.operations[0].description
    replay = ReplayResult.load(out / "demo" / "replay.json")
    truth = {error.goal: error for error in replay.goal_errors}["truth"]
    assert truth.position_error_m <= 0.005 and truth.orientation_error_deg <= 3.0, truth


def test_a_run_writes_exactly_the_files_the_stage_table_declares(third_party_run) -> None:
    out, _ = third_party_run
    declared = {
        name.replace(DEMO, "demo/").replace(ROBOT, "left")  # the scene's one robot
        for entry in STAGE_TABLE
        for name in entry.writes
    } | {
        "run.json",
        "summary.json",
    }
    written = {
        str(path.relative_to(out))
        for path in out.rglob("*")
        if path.is_file() and path.relative_to(out).parts[0] != "report"
    }
    assert written == declared


def test_the_executor_is_given_the_true_start_and_replay_json_says_so(third_party_run) -> None:
    out, _ = third_party_run
    world = ReplayResult.load(out / "demo" / "replay.json").world
    truth = load_true_poses(SAMPLE_SCENE, "demo")
    assert world.source == "truth"
    assert np.array_equal(world.start_position_m, truth.positions_m[0])
    assert np.array_equal(world.start_quaternion_xyzw, truth.quaternions_xyzw[0])


def test_without_truth_the_world_is_the_reconstruction_and_no_true_goal_is_graded(
    third_party_run, tmp_path: Path
) -> None:
    out, _ = third_party_run
    poses = PosePath.load(out / "demo" / "poses.csv")
    world = world_of(tmp_path, "demo", poses)
    assert world.source == "reconstruction"
    assert np.array_equal(world.start_position_m, poses.positions_m[0])
    replay = ReplayResult.load(out / "demo" / "replay.json")
    reconstructed = [error for error in replay.goal_errors if error.goal != "truth"]
    ungraded = dataclasses.replace(replay, goal_errors=reconstructed)
    assert graded_against_truth(ungraded, tmp_path) is ungraded


def test_rerunning_a_stage_removes_what_it_makes_stale_and_says_so(
    third_party_run, tmp_path: Path
) -> None:
    source, _ = third_party_run
    run = tmp_path / "run"
    shutil.copytree(source, run)
    result = workbench(THIRD_PARTY, "segment", str(run), "--segmenter", "velocity-breaks")
    assert result.returncode == 0, result.stderr
    assert "segmenter re-run: removed the outputs it makes stale" in result.stderr
    assert "demo/plan.json" in result.stderr and "run planner, executor again" in result.stderr
    for stale in ("demo/plan.json", "demo/program.json", "demo/replay.json", "summary.json"):
        assert not (run / stale).exists(), stale
    assert not (run / "report").exists()
    assert (run / "bundle.json").exists() and (run / "demo" / "poses.csv").exists()
    stages = json.loads((run / "run.json").read_text())["stages"]
    assert "planner" not in stages and "executor" not in stages
    assert stages["segmenter"]["name"] == "velocity-breaks"
    assert RunFolder(run).read_record()["stages"]["bundle_selector"]["name"] == "energy"


def test_a_run_closes_with_where_it_was_written_then_its_report(third_party_run) -> None:
    out, printed = third_party_run
    lines = printed.splitlines()
    written = lines.index(f"run of scene 'push_pick_push' written to {out}")
    assert lines[written + 1] == f"report written to {out / 'report' / 'index.html'}"


@pytest.mark.parametrize(("stage", "name"), INSTALLED_IMPLEMENTATIONS)
def test_every_parameter_default_lies_in_its_declared_range(stage: str, name: str) -> None:
    for parameter in INSTALLED.implementations(stage)[name].parameters:
        assert parameter.check(parameter.default) == parameter.default, parameter


def test_the_default_plugins_declare_a_range_for_every_number_but_a_signed_gap() -> None:
    """A push's planned gap may be negative (pressing into the face); every other number of
    the default plugins has a meaningful range."""
    unbounded = {
        (stage, name, parameter.name)
        for stage in STAGES
        for name, implementation in INSTALLED.implementations(stage).items()
        for parameter in implementation.parameters
        if type(parameter.default) in (int, float)
        and (parameter.low, parameter.high, parameter.above) == (None, None, None)
    }
    assert unbounded == {
        (s, n, "push_gap_m") for s, n in [("planner", "pick-push"), ("planner", "hand-mimic")]
    }
