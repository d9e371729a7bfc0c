"""The marimo notebooks run as plain scripts and the report exports to HTML, headless."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from workbench.errors import StageNotInstalledError
from workbench.framework.batch import SceneOutcome
from workbench.framework.cli import main
from workbench.framework.pipeline import Pipeline
from workbench.framework.runfolder import RunFolder
from workbench.framework.table import STAGES
from workbench.io import read_json, write_json
from workbench.report.batch import write_batch_summary
from workbench.scene import Scene

REPO = Path(__file__).resolve().parent.parent
NOTEBOOKS = REPO / "notebooks"
SCENE = REPO / "sample_data" / "push_pick_push"
TIMEOUT_S = 120
HAND_PLANNING = {"bundle_selector": "hand-energy", "planner": "hand-mimic"}


def _run(arguments: list[str], tmp_path: Path) -> subprocess.CompletedProcess:
    """Run a command headless (no DISPLAY), temporary files under tmp_path, no bytecode
    written beside the notebooks."""
    environment = {
        **os.environ,
        "TMPDIR": str(tmp_path),
        "MPLBACKEND": "Agg",
        "PYTHONDONTWRITEBYTECODE": "1",
    }
    environment.pop("DISPLAY", None)
    result = subprocess.run(
        arguments,
        cwd=tmp_path,
        env=environment,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    assert result.returncode == 0, f"{arguments} failed:\n{result.stdout}\n{result.stderr}"
    return result


def test_every_notebook_passes_marimo_check(tmp_path: Path):
    """marimo's own checks, warnings included: cell structure, a name defined in two cells,
    a notebook whose file name shadows a package it imports."""
    notebooks = sorted(str(path) for path in NOTEBOOKS.glob("*.py"))
    marimo = Path(sys.executable).parent / "marimo"
    _run([str(marimo), "check", "--strict", *notebooks], tmp_path)


@pytest.mark.parametrize("notebook", ["track", "calibrate", "segment", "bundle", "report"])
def test_stage_notebook_runs_as_script_on_a_run(notebook: str, run_dir: Path, tmp_path: Path):
    _run([sys.executable, str(NOTEBOOKS / f"{notebook}.py"), "--run", str(run_dir)], tmp_path)


@pytest.mark.parametrize(
    ("notebook", "scene", "implementations"),
    [
        ("plan", "push_pick_push", {}),
        ("replay", "push_pick_push", {}),
        ("hand", "bundle", HAND_PLANNING),
    ],
)
def test_notebooks_run_as_scripts_on_a_replayed_run(
    notebook: str,
    scene: str,
    implementations: dict[str, str],
    replayed: Callable[..., tuple[Scene, RunFolder]],
    tmp_path: Path,
):
    _, run = replayed(scene, **implementations)
    _run([sys.executable, str(NOTEBOOKS / f"{notebook}.py"), "--run", str(run.root)], tmp_path)


@pytest.fixture
def batch_dir(replayed: Callable[..., tuple[Scene, RunFolder]], tmp_path: Path) -> Path:
    """A batch folder: a replayed run of push_pick_push, and a scene that failed."""
    _, run = replayed("push_pick_push")
    out = tmp_path / "runs"
    shutil.copytree(run.root, out / "push_pick_push", ignore=shutil.ignore_patterns("report"))
    broken = "calibrator 'dlt': robot 'left': expected at least 6 points, found 5"
    write_batch_summary(
        out,
        [
            SceneOutcome("push_pick_push", SCENE, out / "push_pick_push", "done", 1),
            SceneOutcome("broken", tmp_path / "broken", out / "broken", "failed", 1, broken),
        ],
    )
    return out


def test_batch_notebook_runs_as_script_on_a_batch_folder(batch_dir: Path, tmp_path: Path):
    _run([sys.executable, str(NOTEBOOKS / "batch.py"), "--runs", str(batch_dir)], tmp_path)


@pytest.mark.usefixtures("no_session_snapshot")
def test_batch_notebook_exports_the_table_and_the_replay_errors(batch_dir: Path, tmp_path: Path):
    marimo = Path(sys.executable).parent / "marimo"
    html = tmp_path / "batch.html"
    notebook = str(NOTEBOOKS / "batch.py")
    _run([str(marimo), "export", "html", notebook, "-o", str(html), "--", "--runs",
          str(batch_dir)], tmp_path)  # fmt: skip
    (NOTEBOOKS / "__marimo__" / "session" / "batch.py.json").unlink(missing_ok=True)
    text = html.read_text(encoding="utf-8")
    assert "figure: replay errors" in text and "data:image/png" in text
    assert "push_pick_push" in text and "expected at least 6 points, found 5" in text


def test_cli_arguments_after_a_double_dash_work_too(run_dir: Path, tmp_path: Path):
    _run([sys.executable, str(NOTEBOOKS / "track.py"), "--", "--run", str(run_dir)], tmp_path)


def test_bundle_notebook_makes_its_own_run_of_the_bundle_scene(tmp_path: Path):
    _run([sys.executable, str(NOTEBOOKS / "bundle.py")], tmp_path)
    made = tmp_path / "workbench-notebook-bundle-bundle"
    bundle = read_json(made / "bundle.json")
    assert len(bundle["members"]) == 3


def test_pipeline_notebook_runs_every_stage_into_its_run_folder(tmp_path: Path):
    out = tmp_path / "out"
    arguments = [sys.executable, str(NOTEBOOKS / "pipeline.py"), "--scene", str(SCENE)]
    _run([*arguments, "--out", str(out)], tmp_path)
    record = read_json(out / "latest" / "run.json")
    assert set(record["stages"]) == set(STAGES)
    for name in ("calibration.json", "segments.json", "bundle.json", "demo/replay.json"):
        assert (out / "latest" / name).exists(), name
    before = sorted(path.name for path in (out / ".stages").iterdir())
    _run([*arguments, "--out", str(out), "--stages", "tracker,calibrator"], tmp_path)
    assert sorted(path.name for path in (out / ".stages").iterdir()) == before  # cached
    marimo = Path(sys.executable).parent / "marimo"
    html = tmp_path / "workbench.html"
    exported = [str(marimo), "export", "html", str(NOTEBOOKS / "pipeline.py"), "-o", str(html)]
    _run([*exported, "--", "--scene", str(SCENE), "--out", str(out)], tmp_path)  # cached stages
    (NOTEBOOKS / "__marimo__" / "session" / "pipeline.py.json").unlink(missing_ok=True)
    assert "data:image/png" in html.read_text(encoding="utf-8")


@pytest.fixture
def no_session_snapshot():
    """Remove the session snapshot `marimo export` leaves in notebooks/__marimo__/."""
    folder = NOTEBOOKS / "__marimo__"
    existed = folder.exists()
    yield
    if existed:
        (folder / "session" / "report.py.json").unlink(missing_ok=True)
    else:
        shutil.rmtree(folder, ignore_errors=True)


def _export(name: str, run_dir: Path, tmp_path: Path) -> str:
    """The HTML `marimo export html` makes of notebooks/<name>.py on `run_dir`."""
    marimo = Path(sys.executable).parent / "marimo"
    html = tmp_path / f"{name}.html"
    notebook = str(NOTEBOOKS / f"{name}.py")
    _run([str(marimo), "export", "html", notebook, "-o", str(html), "--", "--run", str(run_dir)],
         tmp_path)  # fmt: skip
    (NOTEBOOKS / "__marimo__" / "session" / f"{name}.py.json").unlink(missing_ok=True)
    return html.read_text(encoding="utf-8")


def _export_report(run_dir: Path, tmp_path: Path) -> str:
    """The HTML `marimo export html` makes of report.py on `run_dir`."""
    return _export("report", run_dir, tmp_path)


@pytest.mark.usefixtures("no_session_snapshot")
@pytest.mark.parametrize(
    ("notebook", "heading"),
    [
        ("track", "Tracking"),
        ("calibrate", "Calibration"),
        ("segment", "Segmentation"),
        ("bundle", "Trajectory bundle"),
        ("plan", "Plan"),
        ("replay", "Replay"),
    ],
)
def test_stage_notebooks_export_to_html(
    replayed, run_dir: Path, notebook: str, heading: str, tmp_path: Path
):
    # the bundle stage runs in `run_dir`; the planner and executor in the replayed run
    root = run_dir if notebook == "bundle" else replayed("push_pick_push")[1].root
    text = _export(notebook, root, tmp_path)
    assert heading in text and "figure: " in text and "data:image/png" in text


@pytest.mark.usefixtures("no_session_snapshot")
def test_hand_notebook_exports_the_hand_bundle_and_the_openings(
    replayed: Callable[..., tuple[Scene, RunFolder]], tmp_path: Path
):
    _, run = replayed("bundle", **HAND_PLANNING)
    text = _export("hand", run.root, tmp_path)
    demos = ("demo1", "demo2", "demo3")
    for alt in ("figure: hand bundle paths", *(f"figure: gripper opening ({d})" for d in demos)):
        assert alt in text, alt
    assert "bundle selector \\u003Ccode\\u003Ehand-energy" in text and "Members" in text


def _table_row(text: str, first_cell: str) -> str:
    """The cells after `first_cell` in its row of an exported Markdown table (the page holds
    the rendered HTML JSON-escaped: < is \\u003C)."""
    found = re.search(re.escape(first_cell) + r"\\u003C/td\\u003E(.*?)\\u003C/tr\\u003E", text)
    assert found, first_cell
    return found.group(1)


@pytest.mark.usefixtures("no_session_snapshot")
def test_report_exports_to_html_with_every_figure_and_the_metrics(run_dir: Path, tmp_path: Path):
    text = _export_report(run_dir, tmp_path)
    for alt in (
        "figure: calibration grid left cam0",
        "figure: calibration grid left cam1",
        "figure: calibration residuals",
        "figure: robot frames",
        "figure: tracks on cam0",
        "figure: tracks on cam1",
        "figure: tracking visibility (demo)",
        "figure: segments 3D (demo)",
        "figure: speed profile (demo)",
        "figure: bundle paths",
        "figure: bundle envelope",
    ):
        assert alt in text, alt
    assert text.count("data:image/png") >= 11
    assert "Metrics" in text
    assert "calibration cam0 reprojection RMS (px)" in text
    assert "calibration leave-one-out RMS (mm)" in text
    assert "Stages: plugins and parameters" in text


def test_a_failed_run_keeps_its_attempt_and_its_report_shows_what_is_missing(
    run_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
):
    out = tmp_path / "run"

    def stop_at_the_planner(pipeline: Pipeline, stage: str, scene: Scene, run: RunFolder):
        """The perception stages' files, as the pipeline writes them, then no planner."""
        if stage == "planner":
            raise StageNotInstalledError("planner")
        shutil.copytree(
            run_dir, run.root, ignore=shutil.ignore_patterns("report"), dirs_exist_ok=True
        )
        return {}

    monkeypatch.setattr(Pipeline, "run_stage", stop_at_the_planner)
    assert main(["run", str(SCENE), "--out", str(out)]) == 2
    assert "no implementation of stage 'planner'" in capsys.readouterr().err
    assert not out.exists()
    attempt = out.with_name("run.failed")
    assert main(["report", str(attempt)]) == 0
    page = (attempt / "report" / "index.html").read_text(encoding="utf-8")
    assert "figure: bundle envelope" in page and "Not in this run" in page
    assert "cdn.jsdelivr.net" not in page
    assert (attempt / "report" / "assets").is_dir()
    assert not list(attempt.glob(".report-*"))  # the temporary folder is gone


def test_report_of_a_folder_that_is_no_run(tmp_path: Path, capsys: pytest.CaptureFixture):
    assert main(["report", str(tmp_path)]) == 2
    assert "not a run folder (no run.json)" in capsys.readouterr().err
    assert not (tmp_path / "report").exists()


def test_report_compared_with_a_folder_that_is_no_run(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture
):
    assert main(["report", str(run_dir), "--compare", str(tmp_path)]) == 2
    assert f"{tmp_path}: not a run folder (no run.json)" in capsys.readouterr().err


def test_report_compares_two_planners_on_the_same_scene(
    replayed: Callable[..., tuple[Scene, RunFolder]], tmp_path: Path
):
    _, hand = replayed("bundle", **HAND_PLANNING)
    _, pick_push = replayed("bundle")
    run = tmp_path / "run"
    shutil.copytree(hand.root, run, ignore=shutil.ignore_patterns("report"))
    assert main(["report", str(run), "--compare", str(pick_push.root)]) == 0
    text = (run / "report" / "index.html").read_text(encoding="utf-8")
    assert "Compared with another run" in text
    for first_cell, planner in (("this run", "hand-mimic"), ("compared", "pick-push")):
        row = _table_row(text, first_cell)  # demo1's row: planner, errors, ..., result
        assert planner in row and "pass" in row, row
        assert re.search(r"\d+\.\d\d / \d+\.\d\d", row), row  # mm / deg against a goal
    for alt in ("figure: hand bundle paths", "figure: gripper opening (demo1)"):
        assert alt in text, alt


@pytest.mark.usefixtures("no_session_snapshot")
def test_report_of_a_replayed_run_shows_the_plan_the_replay_and_their_metrics(
    replayed: Callable[[str], tuple[Scene, RunFolder]], tmp_path: Path
):
    _, run = replayed("push_pick_push")
    text = _export_report(run.root, tmp_path)
    alts = [
        "figure: plan timeline (demo)",
        "figure: tool path 3D (demo)",
        "figure: replay path (demo)",
    ]
    if run.demo_path("demo", "replay_frames.npz").exists():
        alts.append("figure: replay snapshots (demo)")
    for alt in alts:
        assert alt in text, alt
    assert "left" in _table_row(text, "pick_place")  # the plan's table: operation, robot, ...
    for metric, tolerance in (
        ("replay demo final position error vs truth goal (mm)", "5.0"),
        ("replay demo final orientation error vs truth goal (deg)", "3.0"),
        ("replay demo segment 1 (constrained) mean path deviation (mm)", "15.0"),
        ("replay demo segment 3 (unconstrained) mean path deviation (mm)", "10.0"),
        ("replay demo largest slip (mm)", "2.0"),
    ):
        row = _table_row(text, metric)
        assert f"= {tolerance}" in row and "pass" in row, (metric, row)
    assert "final position error vs reconstructed goal (mm)" in text  # the replay's table


@pytest.mark.usefixtures("no_session_snapshot")
def test_report_of_a_scene_with_a_partial_truth_grades_what_it_can(run_dir: Path, tmp_path: Path):
    """truth/demo/ without visibility.csv and labels.csv: no tracking grade, the rest as usual."""
    scene = tmp_path / "scene"
    scene.mkdir()
    shutil.copy(SCENE / "scene.toml", scene / "scene.toml")
    for folder in ("calibration", "demonstrations"):
        (scene / folder).symlink_to(SCENE / folder)
    shutil.copytree(SCENE / "truth", scene / "truth", ignore=shutil.ignore_patterns(
        "visibility.csv", "labels.csv"))  # fmt: skip
    run = tmp_path / "run"
    shutil.copytree(run_dir, run, ignore=shutil.ignore_patterns("report"))
    write_json(run / "run.json", read_json(run / "run.json") | {"scene": str(scene)})
    text = _export_report(run, tmp_path)
    assert "object demo position RMS (mm)" in text
    assert "tracking demo median error (px)" not in text
    assert "figure: tracks on cam0" in text and "figure: segments 3D (demo)" in text
