"""`workbench report` on a damaged run: the stage files run.json promises that are missing or
cannot be read are marked, no figure resting on one is graded, the command warns and writes
the report (exit 0); the export dies with its parent and a killed report's temporary folder
goes with the next report."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from workbench.framework.cli import main
from workbench.framework.runfolder import RunFolder
from workbench.grading.metrics import metric_rows
from workbench.report.export import remove_stale_reports
from workbench.report.replay import comparison_rows
from workbench.report.runs import load_run

BIN = Path(sys.executable).parent
CHILD_WAIT_S = 60
GONE_WITHIN_S = 1.0  # SIGKILL at once; unasked, the export ends when it first writes (2 s on)


@pytest.fixture
def damaged_run(replayed: Callable[..., tuple], tmp_path: Path) -> Path:
    """A copy of a replayed run of push_pick_push, to be damaged by the test."""
    _, run = replayed("push_pick_push")
    copy = tmp_path / "run"
    shutil.copytree(run.root, copy)
    return copy


def results(run: Path, prefix: str) -> list[str]:
    """The metrics table's results of the rows whose metric starts with `prefix`."""
    return [row["result"] for row in metric_rows(load_run(run)) if row["metric"].startswith(prefix)]


def test_a_deleted_plan_is_marked_and_the_replay_not_graded(damaged_run: Path) -> None:
    assert "pass" in results(damaged_run, "replay demo final position")  # whole, it passes
    (damaged_run / "demo" / "plan.json").unlink()
    view = load_run(damaged_run)
    assert view.problems["demo/plan.json"].startswith("missing (run.json records the planner")
    assert "demo" not in view.plans
    assert results(damaged_run, "file demo/plan.json") == ["MISSING"]
    replay = results(damaged_run, "replay demo")
    assert replay and all(r.startswith("not graded: demo/plan.json") for r in replay if r)
    assert "pass" in results(damaged_run, "calibration")  # calibration.json rests on no plan
    (compared,) = comparison_rows({"this run": view})
    assert compared["result"].startswith("not graded: demo/plan.json"), compared


def test_truncated_tracks_and_a_corrupt_replay_are_unreadable(damaged_run: Path) -> None:
    tracks = damaged_run / "demo" / "tracks.npz"
    tracks.write_bytes(tracks.read_bytes()[:2000])
    (damaged_run / "demo" / "replay.json").write_text('{"goal_errors": [', encoding="utf-8")
    view = load_run(damaged_run)
    assert view.problems["demo/tracks.npz"].startswith("cannot be read")
    assert view.problems["demo/replay.json"].startswith("cannot be read")
    assert "demo" not in view.tracks and "demo" not in view.replays
    assert results(damaged_run, "file demo/tracks.npz") == ["UNREADABLE"]
    assert results(damaged_run, "replay demo") == []
    assert results(damaged_run, "tracking demo") == []  # no figure of the unreadable tracks
    for result in results(damaged_run, "object demo"):  # the reconstruction rests on them
        assert result.startswith("not graded: demo/tracks.npz")


def dead_pid() -> int:
    """The id of a process that has ended."""
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_report_of_a_damaged_run_warns_marks_and_cleans_up(
    damaged_run: Path, capsys: pytest.CaptureFixture
) -> None:
    (damaged_run / "demo" / "plan.json").unlink()
    stale = [damaged_run / f".report-{dead_pid()}-x", damaged_run / ".report-x"]
    for folder in stale:
        (folder / "assets").mkdir(parents=True)
    assert main(["report", str(damaged_run)]) == 0
    warning = capsys.readouterr().err
    assert warning.count("workbench: warning:") == 1, warning
    assert "demo/plan.json missing" in warning
    page = (damaged_run / "report" / "index.html").read_text(encoding="utf-8")
    assert "Missing or unreadable files" in page and "MISSING" in page
    assert "not graded: demo/plan.json" in page
    assert not any(folder.exists() for folder in stale)
    assert list(damaged_run.glob(".report-*")) == []


def children(pid: int) -> list[int]:
    """The ids of the processes whose parent is `pid` (Linux /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:  # ended meanwhile
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def alive(pid: int) -> bool:
    """Whether `pid` runs (a zombie, ended but not yet reaped, does not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_the_export_dies_with_a_killed_report(tmp_path: Path) -> None:
    """SIGKILL of `workbench report` during the export stops marimo too; the temporary folder
    it leaves goes with the next report's clean-up."""
    run = tmp_path / "run"
    run.mkdir()
    record = {"scene": str(tmp_path / "no-scene"), "stages": {}}
    (run / "run.json").write_text(json.dumps(record), encoding="utf-8")
    report = subprocess.Popen(
        [str(BIN / "workbench"), "report", str(run)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline, exports = time.monotonic() + CHILD_WAIT_S, []
    while not exports:
        assert report.poll() is None and time.monotonic() < deadline, "no export started"
        exports = children(report.pid)
        time.sleep(0.05)
    os.kill(report.pid, signal.SIGKILL)
    report.wait()
    deadline = time.monotonic() + GONE_WITHIN_S
    while any(alive(pid) for pid in exports) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(alive(pid) for pid in exports), "the export outlived its parent"
    left = list(run.glob(".report-*"))
    assert left, "the killed report's temporary folder"
    assert remove_stale_reports(RunFolder(run)) == left
    assert list(run.glob(".report-*")) == []
