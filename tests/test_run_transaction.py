"""A run is a transaction: it lands whole or leaves its folder as it was, one run at a time."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest
from bad_input.case import snapshot, write_earlier_run
from scenes import SETTINGS, write_scene

from workbench.api import StageImplementation
from workbench.framework import cli, transaction
from workbench.framework.cli import main
from workbench.framework.hookspecs import HOOK_API_VERSION, hookimpl
from workbench.framework.plugins import PluginManager
from workbench.framework.transaction import (
    RunFolderError,
    failed_attempt,
    recover,
    run_lock,
    run_transaction,
    sibling,
)

SHORT_SCENE = Path(__file__).parent / "fixtures" / "scenes" / "short_push"


def test_a_failed_run_leaves_the_earlier_run_as_it_was_and_keeps_the_attempt(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """The tiny scene's noise frames hold no marker: the tracker, the first stage, fails."""
    scene = write_scene(tmp_path / "scene")
    earlier = write_earlier_run(tmp_path)
    before = snapshot(earlier)
    assert main(["run", str(scene), "--out", str(earlier), "--no-report"]) == 2
    message = capsys.readouterr().err
    assert snapshot(earlier) == before
    attempt = failed_attempt(earlier)
    assert f"{earlier} was left as it was; this attempt is in {attempt}" in message
    record = json.loads((attempt / "run.json").read_text())
    assert record["stages"] == {}  # this run's stages only, none of the earlier run's
    error_line = next(line for line in message.splitlines() if "workbench: error: " in line)
    assert (attempt / "error.log").read_text().strip() == error_line.removeprefix(
        "workbench: error: "
    )
    assert sorted(path.name for path in tmp_path.iterdir()) == ["run", "run.failed", "scene"]


def test_a_second_failure_replaces_the_kept_attempt(tmp_path: Path) -> None:
    scene, out = write_scene(tmp_path / "scene"), tmp_path / "out"
    for _ in range(2):
        assert main(["run", str(scene), "--out", str(out), "--no-report"]) == 2
    assert not out.exists()
    assert sorted(path.name for path in tmp_path.iterdir()) == ["out.failed", "scene"]


def test_a_committed_transaction_replaces_the_folder_whole(tmp_path: Path) -> None:
    target = tmp_path / "run"
    target.mkdir()
    (target / "run.json").write_text("{}")
    (target / "stale.csv").write_text("old")
    with run_transaction(target) as transaction:
        (transaction.staging / "run.json").write_text('{"new": 1}')
        assert (target / "stale.csv").is_file()  # nothing lands before the commit
        transaction.commit()
    assert snapshot(target) == {"run.json": b'{"new": 1}'}
    assert sorted(path.name for path in tmp_path.iterdir()) == ["run"]


def test_a_stage_run_starts_from_a_copy_of_the_run(tmp_path: Path) -> None:
    target = tmp_path / "run"
    target.mkdir()
    (target / "run.json").write_text("{}")
    with pytest.raises(ZeroDivisionError), run_transaction(target, True) as transaction:
        (transaction.staging / "run.json").write_text('{"changed": 1}')
        raise ZeroDivisionError
    assert snapshot(target) == {"run.json": b"{}"}
    log = (failed_attempt(target) / "error.log").read_text()
    assert "Traceback" in log and "ZeroDivisionError" in log


def test_an_interrupted_commit_is_undone_or_finished_by_the_next_run(tmp_path: Path) -> None:
    target = tmp_path / "run"
    previous, staging = sibling(target, "previous"), sibling(target, "staging-1")
    previous.mkdir()
    (previous / "run.json").write_text("earlier")
    staging.mkdir()
    recover(target)  # killed between the two renames: the earlier run comes back
    assert snapshot(target) == {"run.json": b"earlier"}
    assert sorted(path.name for path in tmp_path.iterdir()) == ["run"]
    previous.mkdir()
    recover(target)  # killed after the commit, while removing the previous run
    assert not previous.exists() and snapshot(target) == {"run.json": b"earlier"}


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (lambda root: (root / "out").write_text("x"), "is a file"),
        (lambda root: (root / "file").write_text("x"), "is a file"),
        (
            lambda root: (root / "out").mkdir() or (root / "out" / "notes.txt").write_text("x"),
            "holds files but no run.json",
        ),
    ],
    ids=["out is a file", "out under a file", "out a folder that is no run"],
)
def test_an_output_folder_that_cannot_take_a_run_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture, make, expected: str
) -> None:
    scene = write_scene(tmp_path / "scene")
    make(tmp_path)
    out = tmp_path / ("file/run" if (tmp_path / "file").exists() else "out")
    before = snapshot(tmp_path / "out")
    assert main(["run", str(scene), "--out", str(out)]) == 2
    message = capsys.readouterr().err
    assert expected in message and "Traceback" not in message
    assert snapshot(tmp_path / "out") == before


def test_an_output_folder_where_nothing_can_be_written_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    scene = write_scene(tmp_path / "scene")
    assert main(["run", str(scene), "--out", "/sys/workbench-run"]) == 2
    message = capsys.readouterr().err
    assert "/sys" in message and "Traceback" not in message


HOLD_LOCK = """
import sys, time
from pathlib import Path
from workbench.framework.transaction import run_lock
with run_lock(Path(sys.argv[1])):
    print("locked", flush=True)
    time.sleep(60)
"""


def test_a_second_run_into_a_busy_folder_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    scene, out = write_scene(tmp_path / "scene"), tmp_path / "out"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD_LOCK, str(out)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert main(["run", str(scene), "--out", str(out)]) == 2
        message = capsys.readouterr().err
        assert f"{out} is being written by another workbench run (process {holder.pid})" in message
        assert not out.exists()
    finally:
        holder.kill()
        holder.wait()
    with run_lock(out):  # released when its holder died, however it died
        pass
    assert sorted(path.name for path in tmp_path.iterdir()) == ["scene"]


def test_a_lock_file_removed_by_its_holder_is_not_taken_twice(tmp_path: Path) -> None:
    target = tmp_path / "run"
    with run_lock(target), pytest.raises(RunFolderError, match="being written by another"):
        run_lock(target).__enter__()
    assert not sibling(target, "lock").exists()
    with run_lock(target):
        assert sibling(target, "lock").read_text() == f"process {os.getpid()}\n"


def test_two_runs_started_together_into_one_folder_one_runs_one_is_refused(
    tmp_path: Path,
) -> None:
    out = tmp_path / "out"
    command = [sys.executable, "-m", "workbench.framework.cli", "run", str(SHORT_SCENE)]
    command += ["--no-report", "--out"]
    first = subprocess.Popen([*command, str(out)], stderr=subprocess.PIPE, text=True)
    while not sibling(out, "lock").exists() and first.poll() is None:
        time.sleep(0.01)
    second = subprocess.run([*command, str(out)], capture_output=True, text=True)
    first.communicate(timeout=120)
    assert first.returncode == 0
    assert second.returncode == 2
    assert "is being written by another workbench run" in second.stderr
    assert (out / "summary.json").is_file()


def test_without_an_atomic_exchange_the_commit_moves_the_earlier_run_aside(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(transaction, "exchange", lambda first, second: False)
    target = tmp_path / "run"
    target.mkdir()
    (target / "run.json").write_text("earlier")
    with run_transaction(target) as begun:
        (begun.staging / "run.json").write_text("new")
        begun.commit()
    assert snapshot(target) == {"run.json": b"new"}
    assert sorted(path.name for path in tmp_path.iterdir()) == ["run"]


class BuggyTracker:
    def track(self, videos, markers, fps, progress):
        return 1 / 0


def buggy_plugin() -> types.ModuleType:
    module = types.ModuleType("buggy_plugin")
    module.WORKBENCH_HOOK_API = HOOK_API_VERSION
    module.workbench_trackers = hookimpl(
        lambda: [StageImplementation("buggy", BuggyTracker, "divides by zero")]
    )
    return module


def test_a_bug_says_it_is_one_and_where_its_traceback_is_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    manager = PluginManager.discover()
    manager.register(buggy_plugin(), "buggy", "workbench-buggy", "1.0")
    monkeypatch.setattr(cli, "_discover", lambda: manager)
    scene, out = write_scene(tmp_path / "scene"), tmp_path / "out"
    assert main(["run", str(scene), "--out", str(out), "--tracker", "buggy"]) == 1
    message = capsys.readouterr().err
    log = failed_attempt(out) / "error.log"
    assert "internal error: ZeroDivisionError is a bug" in message
    assert f"kept in {log}" in message
    assert "Traceback" in message and "raised in the tracker stage by 'buggy'" in message
    assert "ZeroDivisionError: division by zero" in log.read_text()
    assert not out.exists()


def test_a_stage_failure_names_the_run_folder_not_the_staging_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    write_scene(tmp_path / "scene")
    run = write_earlier_run(tmp_path)
    assert main(["plan", str(run)]) == 2
    message = capsys.readouterr().err
    assert f"planner 'pick-push': {run / 'calibration.json'}: file not found" in message
    assert "staging" not in message
    assert (failed_attempt(run) / "error.log").read_text().count("staging") == 0


def test_the_default_run_folder_stays_under_runs_whatever_the_scene_is_called(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = {**SETTINGS, "name": "../../a scene/..\\here"}
    scene = write_scene(tmp_path / "work" / "scene", settings)
    monkeypatch.chdir(tmp_path / "work")
    assert main(["run", str(scene), "--no-report"]) == 2  # the tiny scene's tracker finds nothing
    assert "runs/a-scene-..-here.failed" in capsys.readouterr().err
    assert sorted(path.name for path in tmp_path.iterdir()) == ["work"]
    assert sorted(path.name for path in (tmp_path / "work" / "runs").iterdir()) == [
        "a-scene-..-here.failed"
    ]


def test_a_run_through_a_link_lands_in_the_folder_it_points_to(tmp_path: Path) -> None:
    target, link = tmp_path / "runs" / "real", tmp_path / "link"
    target.mkdir(parents=True)
    link.symlink_to(target)
    with run_transaction(link) as begun:
        (begun.staging / "run.json").write_text("new")
        begun.commit()
    assert link.is_symlink() and snapshot(target) == {"run.json": b"new"}
    assert sorted(path.name for path in (tmp_path / "runs").iterdir()) == ["real"]


def test_the_working_folder_is_never_the_run_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    scene = write_scene(tmp_path / "scene")
    (tmp_path / "here").mkdir()
    monkeypatch.chdir(tmp_path / "here")
    for out in (".", ".."):
        assert main(["run", str(scene), "--out", out]) == 2
        assert "holds the working folder" in capsys.readouterr().err
    assert not any((tmp_path / "here").iterdir())
