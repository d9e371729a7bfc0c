"""Batch benchmark: 8 scenes through `workbench batch` on a local Dask cluster of 2 worker
processes, against the same 8 run one after another in this process (as `workbench run` runs
each, the report included, imports already warm), in the same benchmark run.

The scenes are copies of the short fixture scene made distinct (each its own name, the k-th
calibrated from k fewer grid points). Figures:

- throughput ratio: the serial wall time over the batch's (the batch's includes starting and
  stopping the cluster); target >= 1.7 on 2 cores;
- engine overhead per scene: the time a scene's worker waited for it after finishing the one
  before (or, for its first, after the batch was submitted), plus the time from the end of its
  run on the worker to its outcome reaching the client: scheduling and transfer. Target: the
  mean under 5 % of a scene's mean run time.

Every run folder of the batch is checked to be the serial one's, but for run.json's start
time and stage seconds and the reports (which show both). The CPU time per scene, serial and
in the batch, and the load average before (others' work on the machine, which the wall times
share the cores with) are printed too. With `--ceiling`, the same scenes are also run without
the engine: in plain `workbench run` processes one after another, then in as many chains of
them side by side as there are workers; the ratio of the two is what the machine itself
allows scenes side by side, a ceiling for the engine's ratio. Prints a table and one JSON
line; exits with status 1 when a target is missed.

    python benchmarks/bench_batch.py [--scenes 8] [--workers 2] [--no-report] [--scene SCENE]
                                     [--ceiling]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from workbench.framework.batch import (
    WORKER_MODULES,
    BatchOptions,
    BatchProgress,
    SceneJob,
    SceneOutcome,
    batch,
    plan_batch,
    run_scene,
    scene_folders,
)
from workbench.framework.engine import dask_client
from workbench.framework.pipeline import Pipeline
from workbench.framework.plugins import PluginManager
from workbench.io import read_json

ROOT = Path(__file__).resolve().parent.parent
SHORT_SCENE = ROOT / "tests" / "fixtures" / "scenes" / "short_push"
RATIO_TARGET = 1.7
OVERHEAD_TARGET = 0.05


def make_scenes(root: Path, count: int, source: Path = SHORT_SCENE) -> list[Path]:
    """`count` distinct copies of the scene `source`: scene-<k> keeps all but k grid points."""
    for index in range(count):
        scene = root / f"scene-{index}"
        shutil.copytree(source, scene)
        toml = scene / "scene.toml"
        text = toml.read_text()
        toml.write_text(
            re.sub(r'^name = ".*"$', f'name = "scene-{index}"', text, count=1, flags=re.M)
        )
        robot = scene / "calibration" / "left" / "robot.csv"
        lines = robot.read_text().splitlines()
        robot.write_text("\n".join(lines[: len(lines) - 3 * index]) + "\n")
    return scene_folders([root])


class ReceiptProgress(BatchProgress):
    """Progress that notes when each scene's outcome reached the client."""

    def __init__(self, total: int) -> None:
        super().__init__(total, draw=lambda label, done, total: None)
        self.received: dict[str, float] = {}

    def finished(self, label: str, status: str) -> None:
        self.received[label] = time.time()
        super().finished(label, status)


def engine_overheads(
    outcomes: list[SceneOutcome], received: dict[str, float], submitted: float
) -> list[float]:
    """Per scene: its wait on its worker after the worker's previous scene (or the submission)
    plus the time from its end on the worker to its outcome at the client, in seconds."""
    overheads, free = [], {}
    for outcome in sorted(outcomes, key=lambda outcome: outcome.started):
        wait = outcome.started - max(free.get(outcome.worker, submitted), submitted)
        overheads.append(wait + received[outcome.run.name] - outcome.finished)
        free[outcome.worker] = outcome.finished
    return overheads


def comparable(run: Path) -> dict[str, object]:
    """A run folder's files but the report; run.json without start time and seconds."""
    files = {
        str(path.relative_to(run)): path.read_bytes()
        for path in sorted(run.rglob("*"))
        if path.is_file() and path.relative_to(run).parts[0] not in ("report", "run.json")
    }
    record = read_json(run / "run.json")
    record.pop("started")
    for stage in record["stages"].values():
        stage.pop("seconds")
    return {**files, "run.json": record}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", type=int, default=8)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-report", action="store_true")
    parser.add_argument(
        "--scene",
        type=Path,
        default=SHORT_SCENE,
        help="the scene copied (default: the short fixture scene, a few seconds a run)",
    )
    parser.add_argument(
        "--ceiling",
        action="store_true",
        help="also run the scenes in plain `workbench run` processes side by side",
    )
    arguments = parser.parse_args()
    report = not arguments.no_report
    pipeline = Pipeline(PluginManager.discover())
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        scenes = make_scenes(root / "scenes", arguments.scenes, arguments.scene)
        serial_out, batch_out = root / "serial", root / "batch"
        load = os.getloadavg()[0]
        started, cpu = time.perf_counter(), cpu_seconds()
        for scene in scenes:  # as `workbench run` runs each scene, one after another
            outcome = run_scene(run_scene_job(scene, serial_out, pipeline, report))
            assert outcome.status == "done", outcome.error
        serial_s, serial_cpu = time.perf_counter() - started, cpu_seconds() - cpu

        progress = ReceiptProgress(len(scenes))
        started = time.perf_counter()
        with dask_client(arguments.workers, preload=WORKER_MODULES) as client:
            cluster_s, submitted = time.perf_counter() - started, time.time()
            cpu = sum(client.run(cpu_seconds).values()) + cpu_seconds(children=False)
            options = BatchOptions(report=report)
            outcomes = batch(scenes, batch_out, pipeline, options, client, progress)
            batch_cpu = sum(client.run(cpu_seconds).values()) + cpu_seconds(children=False) - cpu
        batch_s = time.perf_counter() - started
        assert all(outcome.status == "done" for outcome in outcomes), outcomes
        for outcome in outcomes:
            name = outcome.run.name
            assert comparable(batch_out / name) == comparable(serial_out / name), name
        plain = (
            ceiling(scenes, root / "plain", arguments.workers, report) if arguments.ceiling else {}
        )
    print(f"load average before        {load:7.2f} (other work on the machine)")
    print(f"cluster start              {cluster_s:7.1f} s")
    figures = summarise(serial_s, batch_s, outcomes, progress, submitted, arguments)
    per_scene = {"serial": serial_cpu / len(scenes), "batch": batch_cpu / len(scenes)}
    print(
        f"CPU per scene              {per_scene['serial']:7.1f} s serial, "
        f"{per_scene['batch']:.1f} s in the batch (workers, their exports, the scheduler)"
    )
    extra = {f"{name}_cpu_per_scene_s": round(value, 2) for name, value in per_scene.items()}
    if plain:
        print(
            f"plain processes              {plain['plain_one_s']:.1f} s one after another, "
            f"{plain['plain_side_by_side_s']:.1f} s {arguments.workers} side by side: "
            f"{plain['ceiling_ratio']:.2f} x (the machine's ceiling, no engine)"
        )
    print(json.dumps({**figures, "load_average": round(load, 2), **extra, **plain}))
    if (
        figures["throughput_ratio"] < RATIO_TARGET
        or figures["overhead_fraction"] >= OVERHEAD_TARGET
    ):
        sys.exit(1)


def ceiling(scenes: list[Path], out: Path, processes: int, report: bool) -> dict[str, float]:
    """The scenes in plain `workbench run` processes one after another, then in `processes`
    chains of them side by side: the throughput ratio the machine allows without the engine.
    Returns the figures."""
    one_s = plain_processes(scenes, out / "one", 1, report)
    side_by_side_s = plain_processes(scenes, out / "side_by_side", processes, report)
    ratio = one_s / side_by_side_s
    return {
        "plain_one_s": round(one_s, 2),
        "plain_side_by_side_s": round(side_by_side_s, 2),
        "ceiling_ratio": round(ratio, 3),
    }


def plain_processes(scenes: list[Path], out: Path, processes: int, report: bool) -> float:
    """Wall time (s) of `processes` chains side by side, the k-th running every
    `processes`-th scene in `workbench run` processes one after another."""
    workbench = Path(sys.executable).with_name("workbench")
    flags = [] if report else ["--no-report"]

    def chain(start: int) -> None:
        for scene in scenes[start::processes]:
            command = [str(workbench), "run", str(scene), "--out", str(out / scene.name), *flags]
            finished = subprocess.run(command, capture_output=True, text=True)
            if finished.returncode != 0:
                raise RuntimeError(f"{' '.join(command)} failed:\n{finished.stderr[-2000:]}")

    started = time.perf_counter()
    with ThreadPoolExecutor(processes) as chains:
        list(chains.map(chain, range(processes)))
    return time.perf_counter() - started


def cpu_seconds(children: bool = True) -> float:
    """This process's CPU time (user and system), with its reaped children's when asked."""
    times = os.times()
    own = times.user + times.system
    return own + (times.children_user + times.children_system if children else 0.0)


def run_scene_job(scene: Path, out: Path, pipeline: Pipeline, report: bool) -> SceneJob:
    """The job `workbench batch` would give a worker, run here instead."""
    (job,), _ = plan_batch([scene], out, pipeline, force=True, report=report)
    return job


def summarise(
    serial_s: float,
    batch_s: float,
    outcomes: list[SceneOutcome],
    progress: ReceiptProgress,
    submitted: float,
    arguments: argparse.Namespace,
) -> dict[str, float]:
    """Print the figures; return them."""
    scene_s = [outcome.seconds for outcome in outcomes]
    overheads = engine_overheads(outcomes, progress.received, submitted)
    mean_scene = sum(scene_s) / len(scene_s)
    mean_overhead = sum(overheads) / len(overheads)
    figures = {
        "scenes": len(outcomes),
        "workers": arguments.workers,
        "report": not arguments.no_report,
        "serial_s": round(serial_s, 2),
        "batch_s": round(batch_s, 2),
        "throughput_ratio": round(serial_s / batch_s, 3),
        "mean_scene_s": round(mean_scene, 2),
        "mean_overhead_s": round(mean_overhead, 4),
        "max_overhead_s": round(max(overheads), 4),
        "overhead_fraction": round(mean_overhead / mean_scene, 4),
    }
    print(f"serial, one after another  {serial_s:7.1f} s")
    print(f"batch, {arguments.workers} workers           {batch_s:7.1f} s (cluster start included)")
    print(f"throughput ratio           {serial_s / batch_s:7.2f} x (target >= {RATIO_TARGET})")
    print(
        f"engine overhead per scene  {mean_overhead * 1000:7.1f} ms mean, "
        f"{max(overheads) * 1000:.1f} ms max: {100 * mean_overhead / mean_scene:.2f} % of a "
        f"scene's {mean_scene:.1f} s (target < {100 * OVERHEAD_TARGET:.0f} %)"
    )
    return figures


if __name__ == "__main__":
    main()
