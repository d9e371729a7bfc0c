"""`workbench batch`: scenes side by side on Dask, each run folder as `workbench run` makes it.

The scenes are copies of the short fixture scene made distinct: each its own name, and
push_b calibrated from fewer grid points; `broken` keeps five grid points, too few for the
calibrator. Per run, run.json's start time and stage seconds are the only difference allowed
(the reports, which show both, are left out: --no-report on both sides).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from bad_input.case import snapshot
from bad_input.run_cases import first_grid_points

from workbench.framework import batch as batch_module
from workbench.framework.batch import (
    DONE,
    FAILED,
    SKIPPED,
    BatchOptions,
    SceneOutcome,
    batch,
    plan_batch,
    scene_folders,
)
from workbench.framework.cli import main
from workbench.framework.engine import Started, map_all
from workbench.framework.pipeline import Pipeline, StageChoice
from workbench.framework.plugins import PluginManager
from workbench.framework.runfolder import RunFolder
from workbench.io import read_csv
from workbench.report.batch import COLUMNS, write_batch_summary
from workbench.simulation.families import render_family

SHORT_SCENE = Path(__file__).parent / "fixtures" / "scenes" / "short_push"
GOOD = ("push_a", "push_b")
NO_REPORT = BatchOptions(report=False)


def copy_scene(root: Path, name: str, grid_points: int | None = None) -> Path:
    """The short scene as `root/name`, named `name`, keeping its first `grid_points` grid
    points when given."""
    work = root / f".{name}"
    shutil.copytree(SHORT_SCENE, work / "scene")
    toml = work / "scene" / "scene.toml"
    toml.write_text(toml.read_text().replace('name = "short_push"', f'name = "{name}"'))
    if grid_points is not None:
        first_grid_points(grid_points)(work)
    scene = (work / "scene").rename(root / name)
    work.rmdir()
    return scene


@pytest.fixture(scope="module")
def scenes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of three scenes: push_a, push_b and broken."""
    root = tmp_path_factory.mktemp("scenes") / "scenes"
    root.mkdir()
    copy_scene(root, "push_a")
    copy_scene(root, "push_b", grid_points=24)
    copy_scene(root, "broken", grid_points=5)
    return root


@pytest.fixture(scope="module")
def alone(scenes: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The good scenes, each run alone with `workbench run`."""
    out = tmp_path_factory.mktemp("alone")
    for name in GOOD:
        assert main(["run", str(scenes / name), "--out", str(out / name), "--no-report"]) == 0
    return out


@pytest.fixture(scope="module")
def client() -> Iterator[object]:
    """A client on an in-process Dask cluster of two single-threaded workers."""
    from distributed import Client, LocalCluster

    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0")
        as cluster,
        Client(cluster) as engine,
    ):  # fmt: skip
        yield engine


def comparable(run: Path) -> dict[str, object]:
    """Every file of a run folder by path; run.json without its start time and seconds."""
    files = snapshot(run)
    record = json.loads(files.pop("run.json"))
    record.pop("started")
    for stage in record["stages"].values():
        stage.pop("seconds")
    return {**files, "run.json": record}


def assert_as_run_alone(out: Path, alone: Path) -> None:
    for name in GOOD:
        assert comparable(out / name) == comparable(alone / name), name


def pipeline() -> Pipeline:
    return Pipeline(PluginManager.discover())


def test_a_batch_on_an_in_process_cluster_runs_each_scene_as_workbench_run_does(
    scenes: Path, alone: Path, client: object, tmp_path: Path
) -> None:
    out = tmp_path / "runs"
    outcomes = batch(scene_folders([scenes]), out, pipeline(), NO_REPORT, client)
    status = {outcome.name: outcome.status for outcome in outcomes}
    assert status == {"broken": FAILED, "push_a": DONE, "push_b": DONE}
    broken = next(outcome for outcome in outcomes if outcome.status == FAILED)
    for fragment in ("calibrator 'dlt'", "robot 'left'", "expected at least 6 points, found 5"):
        assert fragment in broken.error
    assert broken.attempts == 1  # bad input is not retried
    assert (out / "broken.failed" / "error.log").is_file() and not (out / "broken").exists()
    assert_as_run_alone(out, alone)

    summary = json.loads((out / "batch.json").read_text())
    assert summary["counts"] == {DONE: 2, SKIPPED: 0, FAILED: 1}
    rows = {
        row[0]: dict(zip(COLUMNS, row, strict=True)) for row in read_csv(out / "batch.csv", COLUMNS)
    }
    for name in GOOD:
        figures = json.loads((alone / name / "summary.json").read_text())["executor"]["demo"]
        assert float(rows[name]["replay_position_mm"]) == figures["truth_goal"]["position_mm"]
        assert rows[name]["replay_goal"] == "truth" and float(rows[name]["executor_s"]) > 0
    assert "expected at least 6 points, found 5" in rows["broken"]["error"]
    page = (out / "index.html").read_text()
    assert all(name in page for name in (*GOOD, "broken")) and "<script" not in page


def test_a_rerun_skips_the_scenes_whose_run_is_current(
    scenes: Path, alone: Path, client: object, tmp_path: Path
) -> None:
    out = tmp_path / "runs"
    for name in GOOD:
        shutil.copytree(alone / name, out / name)  # the runs `workbench run` made: current
    before = snapshot(out)
    folders = scene_folders([scenes / name for name in GOOD])
    outcomes = batch(folders, out, pipeline(), NO_REPORT, client)
    assert [outcome.status for outcome in outcomes] == [SKIPPED, SKIPPED]
    summary = ("batch.json", "batch.csv", "index.html")
    assert {path: data for path, data in snapshot(out).items() if path not in summary} == before

    forced = plan_batch(folders, out, pipeline(), force=True, report=False)
    assert [job.target.name for job in forced[0]] == list(GOOD)
    wants_report = plan_batch(folders, out, pipeline(), report=True)  # no report/ yet
    assert len(wants_report[0]) == 2
    other = Pipeline(
        PluginManager.discover(), {"executor": StageChoice(None, {"feedback_gain": 0.5})}
    )
    assert len(plan_batch(folders, out, other, report=False)[0]) == 2


def test_the_content_hash_follows_the_scene_files_and_is_dropped_by_a_stage_rerun(
    scenes: Path, alone: Path, tmp_path: Path
) -> None:
    recorded = RunFolder(alone / "push_a").content_hash()
    assert recorded == pipeline().content_hash(scenes / "push_a")  # `workbench run` recorded it
    scene = tmp_path / "push_a"
    shutil.copytree(scenes / "push_a", scene)
    copied = pipeline().content_hash(scene)
    assert copied != recorded  # another scene folder, which run.json would name
    with (scene / "demonstrations" / "demo" / "cam1.mp4").open("ab") as video:
        video.write(b"\0")
    assert pipeline().content_hash(scene) != copied
    run = tmp_path / "run"
    shutil.copytree(alone / "push_a", run)
    assert main(["replay", str(run)]) == 0
    assert RunFolder(run).content_hash() is None and not RunFolder(run).summary_path.exists()


def test_a_batch_on_two_worker_processes_retries_the_scene_whose_worker_was_killed(
    scenes: Path, alone: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The first worker to start push_a is killed a moment later, mid-run: push_a runs again
    and lands whole, as if run alone."""
    killed: list[Started] = []
    started = batch_module.BatchProgress.started

    def kill_once(progress: batch_module.BatchProgress, event: Started) -> None:
        started(progress, event)
        if event.label == "push_a" and not killed:
            killed.append(event)
            threading.Timer(1.0, os.kill, (event.pid, signal.SIGKILL)).start()

    monkeypatch.setattr(batch_module.BatchProgress, "started", kill_once)
    out = tmp_path / "runs"
    arguments = [str(scenes / name) for name in GOOD]
    assert main(["batch", *arguments, "--out", str(out), "--workers", "2", "--no-report"]) == 0
    assert killed
    rows = {row["scene"]: row for row in json.loads((out / "batch.json").read_text())["scenes"]}
    assert rows["push_a"]["attempts"] == 2 and rows["push_a"]["status"] == DONE
    assert rows["push_b"]["status"] == DONE
    assert_as_run_alone(out, alone)
    assert sorted(path.name for path in out.iterdir()) == [
        "batch.csv", "batch.json", "index.html", *GOOD,
    ]  # fmt: skip


def test_the_batch_page_links_each_report(alone: Path, tmp_path: Path) -> None:
    out = tmp_path / "runs"
    shutil.copytree(alone / "push_a", out / "push_a")
    (out / "push_a" / "report").mkdir()
    (out / "push_a" / "report" / "index.html").write_text("report")
    outcome = SceneOutcome("push_a", tmp_path / "push_a", out / "push_a", SKIPPED)
    write_batch_summary(out, [outcome])
    assert '<a href="push_a/report/index.html"' in (out / "index.html").read_text()
    (row,) = json.loads((out / "batch.json").read_text())["scenes"]
    assert row["report"] == "push_a/report/index.html" and row["headlines"]["executor"]


def _render(recipe: Path, scene: Path, progress: object, overrides: object) -> str:
    (scene / "scene.toml").parent.mkdir(parents=True)
    (scene / "scene.toml").write_text(f"# {recipe.name} {overrides}")
    return scene.name


def test_a_random_family_renders_through_the_engine(client: object, tmp_path: Path) -> None:
    """render_family hands the scenes to render to the engine, which runs each once; a second
    call finds them rendered."""
    handed = []

    def on_engine(function: object, jobs: list[tuple]) -> None:
        handed.append(len(jobs))
        assert map_all(client, _render, jobs) == [scene.name for _, scene, *_ in jobs]

    scenes = render_family(tmp_path, 3, 5, overrides={"lighting.shadow": False}, render=on_engine)
    assert [scene.name for scene in scenes] == ["random-5", "random-6", "random-7"]
    assert all((scene / "scene.toml").read_text().startswith("# random-") for scene in scenes)
    render_family(tmp_path, 3, 5, overrides={"lighting.shadow": False}, render=on_engine)
    assert handed == [3, 0]


def test_the_command_lists_each_failed_scene_and_exits_with_status_2(
    scenes: Path,
    client: object,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture,
) -> None:
    """A scene whose calibration fails and one whose scene.toml does not load: each listed
    with its error, one `workbench: error:` line, batch.csv written."""
    from contextlib import nullcontext

    from workbench.framework import engine

    unreadable = tmp_path / "unreadable"
    shutil.copytree(SHORT_SCENE, unreadable)
    (unreadable / "scene.toml").write_text("name = ")
    monkeypatch.setattr(engine, "dask_client", lambda *arguments: nullcontext(client))
    out = tmp_path / "runs"
    words = ["batch", str(scenes / "broken"), str(unreadable), "--out", str(out), "--no-report"]
    assert main(words) == 2
    message = capsys.readouterr().err
    assert "workbench: scene 'broken' failed: calibrator 'dlt'" in message
    assert "workbench: scene 'unreadable' failed: " in message and "scene.toml" in message
    assert message.count("workbench: error:") == 1
    assert "2 of 2 scenes failed (broken, unreadable)" in message
    rows = read_csv(out / "batch.csv", COLUMNS)
    assert [(row[0], row[1]) for row in rows] == [("broken", FAILED), ("unreadable", FAILED)]
