"""`workbench batch`: many scenes through the whole pipeline at once, on Dask (engine.py).

Each scene runs on a worker as `workbench run` runs it: the same `Pipeline.run` transaction
into its own run folder, RUNS/<run_folder_name(scene name)>, its report written after the
commit. A scene that fails is listed with its error and does not stop the others; a scene
whose worker died is run again, up to the batch's retries (a failure of the scene itself, a
WorkbenchError or a bug, would only fail again and is not retried). A scene whose run folder
is complete and records the content hash this batch would make (content.py) is skipped
unless forced. The summary files are written by workbench/report/batch.py.
"""

from __future__ import annotations

import functools
import threading
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from workbench.errors import WorkbenchError
from workbench.framework import engine
from workbench.framework.engine import Completed, Started, run_all
from workbench.framework.pipeline import Pipeline, StageChoice
from workbench.framework.plugins import PluginManager, PluginWarning
from workbench.framework.progress import TerminalProgress
from workbench.framework.runfolder import RunFolder
from workbench.framework.transaction import check_parents, describe, writable_parent
from workbench.scene import load_scene, run_folder_name

DONE, SKIPPED, FAILED = "done", "skipped", "failed"
WORKER_MODULES = ("workbench.framework.batch", "workbench.report.export")
"""What a local cluster's workers import as they start (the pipeline, the plugins' API)."""


class BatchError(WorkbenchError):
    """The batch cannot start: no scenes, a path that is no scene, clashing run folders."""


@dataclass(frozen=True)
class SceneJob:
    """One scene of a batch: its folder, its run folder, the stage choices, whether to write
    its report."""

    scene: Path
    target: Path
    choices: Mapping[str, StageChoice]
    report: bool = True


@dataclass
class SceneOutcome:
    """What became of one scene: `status` done, skipped or failed; `error` the message of a
    failure, `detail` its error.log text (a bug's traceback); `started`/`finished` the epoch
    seconds of its run on `worker`, `attempts` the runs it took (a worker died in the others)."""

    name: str
    scene: Path
    run: Path
    status: str
    attempts: int = 0
    error: str | None = None
    detail: str | None = None
    warnings: list[str] = field(default_factory=list)
    worker: str | None = None
    started: float | None = None
    finished: float | None = None

    @property
    def seconds(self) -> float | None:
        """The run's wall time on its worker."""
        if self.started is None or self.finished is None:
            return None
        return self.finished - self.started


def _scenes_in(path: Path) -> list[Path]:
    if (path / "scene.toml").is_file():
        return [path]
    if not path.exists():
        raise BatchError(f"{path}: not found; expected a scene folder or a folder holding them")
    if not path.is_dir():
        raise BatchError(f"{path} is a file; expected a scene folder or a folder holding them")
    found = sorted(folder for folder in path.iterdir() if (folder / "scene.toml").is_file())
    if not found:
        raise BatchError(
            f"{path} holds no scene: no scene.toml in it nor in any folder directly inside it"
        )
    return found


def scene_folders(paths: Sequence[Path]) -> list[Path]:
    """The scene folders given (each a scene folder or a folder holding scene folders), each
    once, in order."""
    if not paths:
        raise BatchError("workbench batch expects at least one scene folder, or a folder of them")
    found = [scene.resolve() for path in paths for scene in _scenes_in(path)]
    return list(dict.fromkeys(found))


def check_out(out: Path, scenes: Sequence[Path]) -> None:
    """Refuse a batch folder that is a file, lies under one or lies inside a scene."""
    check_parents(out, "batch folder")
    if out.exists() and not out.is_dir():
        raise BatchError(f"{out} is a file; the batch folder must be a folder (new or earlier)")
    for scene in scenes:
        if out.resolve().is_relative_to(scene):
            raise BatchError(f"{out} lies in the scene folder {scene}; choose a folder outside it")


def is_current(target: Path, digest: str, report: bool) -> bool:
    """Whether `target` holds one whole run recording `digest` (with its report if asked)."""
    run = RunFolder(target)
    try:
        recorded = run.content_hash()
    except WorkbenchError:  # an unreadable run.json: the scene is run again
        return False
    reported = (run.report_dir / "index.html").is_file() or not report
    return recorded == digest and run.summary_path.is_file() and reported


def plan_batch(
    scenes: Sequence[Path],
    out: Path,
    pipeline: Pipeline,
    force: bool = False,
    report: bool = True,
) -> tuple[list[SceneJob], list[SceneOutcome]]:
    """The jobs to run and the outcomes known already: scenes skipped as current, scenes
    whose folder does not load. BatchError when two scenes would share a run folder."""
    jobs, known, names = [], [], {}
    for folder in scenes:
        try:
            scene = load_scene(folder, open_video=pipeline.manager.open_video)
        except WorkbenchError as error:
            target = out / run_folder_name(folder.name)
            known.append(SceneOutcome(folder.name, folder, target, FAILED, error=str(error)))
            continue
        target = out / run_folder_name(scene.name)
        if target in names:
            raise BatchError(
                f"the scenes {names[target]} and {folder} are both named '{scene.name}', so "
                f"both would be written to {target}; rename one (scene.toml's name)"
            )
        names[target] = folder
        if not force and is_current(target, pipeline.content_hash(folder), report):
            known.append(SceneOutcome(scene.name, folder, target, SKIPPED))
        else:
            jobs.append(SceneJob(folder, target, pipeline.choices, report))
    return jobs, known


@functools.cache
def worker_manager() -> PluginManager:
    """The plugins installed where the worker runs, discovered once per process."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PluginWarning)
        manager = PluginManager.discover()
        manager.describe()
    return manager


def dask_setup(worker: Any) -> None:
    """Prepare a worker as it starts (Dask calls this in a preloaded module): discover the
    plugins, and keep OpenCV to one thread. A worker is one core; OpenCV's own pool, a thread
    per core by default, only contends with the other workers for the cores (in a batch of
    two workers on two cores it cost a scene 1.5 s of CPU, 9 %)."""
    import cv2

    cv2.setNumThreads(1)
    worker_manager()


def _failure(error: BaseException) -> tuple[str, str]:
    """A failure's message (with its notes) and its error.log text."""
    notes = getattr(error, "__notes__", [])
    if isinstance(error, WorkbenchError):
        return "; ".join([str(error), *notes]), describe(error)
    kept = getattr(error, "attempt", None)
    where = f"{kept}/error.log and batch.json" if kept else "batch.json"
    message = (
        f"internal error: {type(error).__name__}: {error} (a bug in the workbench or a plugin, "
        f"not a problem with the scene; its traceback is in {where})"
    )
    return "; ".join([message, *notes]), describe(error)


def _worker_address() -> str | None:
    """The address of the Dask worker running this, None outside one."""
    from distributed import get_worker

    try:
        return get_worker().address
    except ValueError:
        return None


def run_scene(job: SceneJob) -> SceneOutcome:
    """Run one scene as `workbench run` does, report included (on a worker)."""
    from workbench.report.export import write_report

    outcome = SceneOutcome(job.scene.name, job.scene, job.target, DONE, started=time.time())
    manager = worker_manager()
    outcome.warnings += manager.problems
    outcome.worker = _worker_address()

    def finish(run: Path) -> None:
        if job.report:
            try:
                write_report(run)
            except WorkbenchError as error:
                outcome.warnings.append(f"no report written: {error}")

    try:
        scene = load_scene(job.scene, open_video=manager.open_video)
        outcome.name = scene.name
        Pipeline(manager, job.choices).run(scene, job.target, finish)
    except Exception as error:
        outcome.status = FAILED
        outcome.error, outcome.detail = _failure(error)
    outcome.finished = time.time()
    return outcome


class BatchProgress:
    """A bar over the batch's scenes on stderr: done, failed, running."""

    def __init__(self, total: int, draw: Callable[[str, int, int], None] | None = None) -> None:
        self.total = total
        self.draw = draw or TerminalProgress()
        self.counts = {DONE: 0, SKIPPED: 0, FAILED: 0}
        self.running: dict[str, Started] = {}
        self._lock = threading.Lock()

    def started(self, started: Started) -> None:
        with self._lock:
            self.running[started.label] = started
            self._show()

    def finished(self, label: str, status: str) -> None:
        with self._lock:
            self.running.pop(label, None)
            self.counts[status] += 1
            self._show()

    def _show(self) -> None:
        counts = ", ".join(f"{count} {status}" for status, count in self.counts.items() if count)
        label = f"scenes ({counts or 'none finished'}; {len(self.running)} running)"
        self.draw(label, sum(self.counts.values()), self.total)


def _from_engine(completed: Completed) -> SceneOutcome:
    job: SceneJob = completed.item
    if completed.lost is not None:
        return SceneOutcome(
            job.scene.name, job.scene, job.target, FAILED, completed.attempts,
            error=f"not run: {completed.lost}; {completed.attempts} attempts",
        )  # fmt: skip
    outcome: SceneOutcome = completed.result
    outcome.attempts = completed.attempts
    return outcome


def run_batch(
    client: Any,
    jobs: Sequence[SceneJob],
    retries: int,
    progress: BatchProgress,
) -> list[SceneOutcome]:
    """Run the jobs on the client's cluster; their outcomes, in the jobs' order."""
    labels = [job.target.name for job in jobs]
    outcomes = {}
    for completed in run_all(client, run_scene, jobs, labels, retries, progress.started):
        outcome = _from_engine(completed)
        progress.finished(completed.item.target.name, outcome.status)
        outcomes[completed.item.target] = outcome
    return [outcomes[job.target] for job in jobs]


def ordered(outcomes: Sequence[SceneOutcome], scenes: Sequence[Path]) -> list[SceneOutcome]:
    """The outcomes in the order the scenes were given."""
    rank = {scene: index for index, scene in enumerate(scenes)}
    return sorted(outcomes, key=lambda outcome: rank.get(outcome.scene, len(rank)))


@dataclass(frozen=True)
class BatchOptions:
    """How a batch runs: on a local cluster of `workers` (None: one per core) or on the
    cluster at `scheduler`; `retries` after a worker's death; `force` runs current scenes."""

    workers: int | None = None
    scheduler: str | None = None
    retries: int = 2
    force: bool = False
    report: bool = True


def batch(
    scenes: Sequence[Path],
    out: Path,
    pipeline: Pipeline,
    options: BatchOptions = BatchOptions(),
    client: Any = None,
    progress: BatchProgress | None = None,
    say: Callable[[str], None] = lambda line: None,
) -> list[SceneOutcome]:
    """Run the scene folders into `out` (on `client`, else on the cluster `options` name: a
    local one has a worker per scene at most) and write the batch's summary; the outcomes in
    the scenes' order. Everything is checked before anything is written: the scenes, the
    batch folder, the choices, the cluster."""
    from workbench.report.batch import write_batch_summary

    check_out(out, scenes)
    writable_parent(out)
    jobs, outcomes = plan_batch(scenes, out, pipeline, options.force, options.report)
    progress = progress or BatchProgress(len(scenes))
    for outcome in outcomes:
        progress.finished(outcome.run.name, outcome.status)
    if jobs:
        workers = min(options.workers or engine.machine_cores(), len(jobs))
        cluster = engine.dask_client(workers, options.scheduler, say, WORKER_MODULES)
        with cluster if client is None else nullcontext(client) as running:
            out.mkdir(parents=True, exist_ok=True)
            outcomes += run_batch(running, jobs, options.retries, progress)
    out.mkdir(parents=True, exist_ok=True)
    outcomes = ordered(outcomes, scenes)
    write_batch_summary(out, outcomes)
    return outcomes


def outcome_line(outcome: SceneOutcome) -> str:
    """One line of the batch's printed table: scene, status, attempts, time, run folder."""
    seconds = "" if outcome.seconds is None else f"{outcome.seconds:.1f}s"
    tries = f"{outcome.attempts} attempts" if outcome.attempts > 1 else ""
    return f"  {outcome.name:<24}{outcome.status:<9}{seconds:>8}  {tries:<11}{outcome.run}"
