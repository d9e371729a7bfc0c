"""Runs killed with SIGKILL at five points: the folder is the earlier run or the whole new one,
never a mix, and the next run into it cleans up and ends byte-identical to an uninterrupted
run.

Each killed run is `workbench run` in a child process whose code is patched to kill itself at
one point; nothing in the workbench knows about these points.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from bad_input.case import snapshot

SHORT_SCENE = Path(__file__).parent / "fixtures" / "scenes" / "short_push"
TIMED = ("started", "seconds")

KILLER = """
import contextlib, os, signal, sys
from workbench.framework import cli, runfolder, transaction
from workbench import io
from workbench.report import export

def die(*args, **kwargs):
    os.kill(os.getpid(), signal.SIGKILL)

def after(function, count=1):
    calls = []
    def patched(*args, **kwargs):
        result = function(*args, **kwargs)
        calls.append(1)
        if len(calls) == count:
            die()
        return result
    return patched

point = sys.argv[1]
if point == "run begun":
    runfolder.RunFolder.start = after(runfolder.RunFolder.start)
elif point == "between stages":
    runfolder.RunFolder.record_stage = after(runfolder.RunFolder.record_stage, 3)
elif point == "writing a file":  # the first file of a demonstration, written but not renamed
    original = io.atomic_path
    @contextlib.contextmanager
    def half_written(path):
        with original(path) as temporary:
            yield temporary
            if path.parent.name == "demo":
                die()
    io.atomic_path = half_written
elif point == "committed":  # the new run in place, the earlier not yet removed
    transaction.exchange = after(transaction.exchange)
elif point == "writing the report":  # the report's temporary folder made, its export begun
    export.export_html = die
sys.exit(cli.main(sys.argv[2:]))
"""

POINTS = ("run begun", "between stages", "writing a file", "committed", "writing the report")


def workbench_run(out: Path, *options: str, kill_at: str | None = None) -> int:
    command = ["-c", KILLER, kill_at] if kill_at else ["-m", "workbench.framework.cli"]
    result = subprocess.run(
        [sys.executable, *command, "run", str(SHORT_SCENE), "--out", str(out), *options],
        capture_output=True,
        text=True,
        timeout=300,
    )
    return result.returncode


def untimed(files: dict[str, bytes | None]) -> dict[str, object]:
    """A run folder's snapshot with run.json's times left out (they differ run to run)."""
    record = json.loads(files["run.json"])
    for key in TIMED:
        record.pop(key, None)
        for stage in record["stages"].values():
            stage.pop(key, None)
    return {**files, "run.json": record}


@pytest.fixture(scope="module")
def uninterrupted_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("uninterrupted") / "run"
    assert workbench_run(out, "--no-report") == 0
    return out


@pytest.fixture(scope="module")
def uninterrupted(uninterrupted_run: Path) -> dict[str, object]:
    return untimed(snapshot(uninterrupted_run))


@pytest.mark.parametrize("point", POINTS)
def test_a_run_killed_then_run_again_ends_as_an_uninterrupted_run(
    point: str, uninterrupted_run: Path, uninterrupted: dict[str, object], tmp_path: Path
) -> None:
    out = tmp_path / "run"
    shutil.copytree(uninterrupted_run, out)
    (out / "earlier.txt").write_text("the earlier run")
    earlier = snapshot(out)
    report = () if point == "writing the report" else ("--no-report",)
    assert workbench_run(out, *report, kill_at=point) == -9
    after_kill = snapshot(out)
    if point in ("committed", "writing the report"):
        assert untimed({k: v for k, v in after_kill.items() if ".report-" not in k}) == (
            uninterrupted
        )
    else:
        assert after_kill == earlier
    assert workbench_run(out, "--no-report") == 0
    assert untimed(snapshot(out)) == uninterrupted
    assert sorted(path.name for path in tmp_path.iterdir()) == ["run"]


def test_a_stage_run_killed_writing_its_file_leaves_the_run_as_it_was(
    uninterrupted_run: Path, uninterrupted: dict[str, object], tmp_path: Path
) -> None:
    out = tmp_path / "run"
    shutil.copytree(uninterrupted_run, out)
    before = snapshot(out)
    command = [sys.executable, "-c", KILLER, "writing a file", "plan", str(out)]
    assert subprocess.run(command, capture_output=True, timeout=300).returncode == -9
    assert snapshot(out) == before
    command = [sys.executable, "-m", "workbench.framework.cli", "replay", str(out)]
    for stage in ("plan", "replay"):
        command[3] = stage
        assert subprocess.run(command, capture_output=True, timeout=300).returncode == 0
    # a stage run alone leaves the summary out, and the whole run's content hash with it
    whole_run = {k: v for k, v in uninterrupted["run.json"].items() if k != "content_hash"}
    expected = {k: v for k, v in uninterrupted.items() if k != "summary.json"}
    assert untimed(snapshot(out)) == {**expected, "run.json": whole_run}
    assert "content_hash" in uninterrupted["run.json"]
    assert sorted(path.name for path in tmp_path.iterdir()) == ["run"]


def _default_interrupt() -> None:
    """Give the child Ctrl-C's default action: a test session started in the background
    (`pytest &`) ignores SIGINT, and a Python child would inherit that and keep ignoring it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize(("signal_number", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_run_says_so_and_leaves_the_earlier_run(
    signal_number: int, status: int, uninterrupted_run: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    shutil.copytree(uninterrupted_run, out)
    earlier = snapshot(out)
    command = [sys.executable, "-m", "workbench.framework.cli", "run", str(SHORT_SCENE)]
    child = subprocess.Popen(
        [*command, "--out", str(out)],
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_interrupt,
    )
    while not list(tmp_path.glob(".run.staging-*/demo/tracks.npz")) and child.poll() is None:
        time.sleep(0.02)
    child.send_signal(signal_number)
    _, message = child.communicate(timeout=120)
    assert child.returncode == status, message
    stopped = "interrupted" if signal_number == signal.SIGINT else "terminated"
    assert f"workbench: {stopped}\n" in message and "Traceback" not in message
    assert f"{out} was left as it was; this attempt is in {out}.failed" in message
    assert snapshot(out) == earlier
    assert (tmp_path / "run.failed" / "error.log").read_text() == f"{stopped}\n"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["run", "run.failed"]
