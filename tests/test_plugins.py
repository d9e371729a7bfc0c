"""Plugins: third-party distributions come in through entry points; broken ones are named."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from workbench.errors import StageNotInstalledError, UnknownImplementationError
from workbench.framework import hookspecs
from workbench.framework.hookspecs import HOOK_API_VERSION, hookimpl
from workbench.framework.plugins import PluginManager, PluginWarning
from workbench.framework.stages import Parameter, StageImplementation
from workbench.framework.table import STAGES
from workbench.model import PixelTracks

FIXTURES = Path(__file__).parent / "fixtures" / "plugins"
ROOT = Path(__file__).parents[1]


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


def workbench(site: Path, *arguments: str) -> subprocess.CompletedProcess:
    """Run the workbench command with the fixture plugins installed."""
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run(
        [sys.executable, "-m", "workbench.framework.cli", *arguments],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_plugins_lists_a_third_party_plugin_and_names_the_broken_one(plugin_site: Path) -> None:
    result = workbench(plugin_site, "plugins")
    assert result.returncode == 0, result.stderr
    assert "centre-tracker (workbench-centre-tracker 0.3.1)" in result.stdout
    assert "tracker" in result.stdout and "centre" in result.stdout
    assert "plugin 'broken' from workbench-broken-plugin failed to load" in result.stderr
    assert "a_module_that_is_not_installed" in result.stderr
    assert "Traceback" not in result.stderr


def test_run_uses_the_chosen_third_party_tracker(
    plugin_site: Path, scene_dir: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    result = workbench(
        plugin_site,
        "run",
        str(scene_dir),
        "--out",
        str(out),
        "--tracker",
        "centre",
        "--set",
        "tracker.offset_px=2.5",
    )
    tracks = PixelTracks.load(out / "demo1" / "tracks.npz")
    width, height = 32, 24
    np.testing.assert_array_equal(tracks.pixels_px[..., 0], (width - 1) / 2 + 2.5)
    np.testing.assert_array_equal(tracks.pixels_px[..., 1], (height - 1) / 2)
    assert tracks.marker_names == ["red", "green", "blue", "yellow", "wrist"]
    record = json.loads((out / "run.json").read_text())
    assert record["stages"]["tracker"]["name"] == "centre"
    assert record["stages"]["tracker"]["parameters"] == {"offset_px": 2.5}
    assert record["scene"] == str(scene_dir.resolve())
    # The broken plugin is reported and the others run. The tiny scene's noise frames hold
    # no calibration marker, so a later stage stops the run with one clear message.
    assert "plugin 'broken'" in result.stderr
    assert result.returncode == 2
    assert "workbench: error: " in result.stderr
    assert "Traceback" not in result.stderr


def test_stage_command_runs_the_tracker_alone(
    plugin_site: Path, scene_dir: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    result = workbench(
        plugin_site, "track", str(scene_dir), "--out", str(out), "--tracker", "centre"
    )
    assert result.returncode == 0, result.stderr
    assert PixelTracks.load(out / "demo1" / "tracks.npz").frame_count == 5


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
    plugin_site: Path, scene_dir: Path, tmp_path: Path, arguments: list[str], message: str
) -> None:
    out = tmp_path / "run"
    result = workbench(plugin_site, "track", str(scene_dir), "--out", str(out), *arguments)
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
    with pytest.raises(ValueError, match="expects a int"):
        implementation.resolve_parameters({"window": "4.5"})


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
