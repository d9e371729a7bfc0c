"""Planning and replay benchmark: planning time per shipped scene (target <= 2 s; the first
paper calls planning time negligible) and replay speed as a multiple of real time.

Runs the perception stages once per scene into a temporary run folder (not timed), then
times the planner and the executor on it. Prints a table and one JSON line.

    python benchmarks/bench_planning.py [--scenes push_pick_push regrasp dual ...]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from workbench.framework.pipeline import Pipeline
from workbench.framework.plugins import PluginManager
from workbench.framework.runfolder import RunFolder
from workbench.model import Plan, ReplayResult
from workbench.scene import load_scene

SAMPLES = Path(__file__).parents[1] / "sample_data"
SCENES = ["push_pick_push", "regrasp", "dual", "push_pick_push_robot_error", "bundle"]
PLANNING_TARGET_S = 2.0


def _timed_stage(pipeline: Pipeline, stage: str, scene, run: RunFolder) -> float:
    started = time.perf_counter()
    pipeline.run_stage(stage, scene, run)
    return time.perf_counter() - started


def measure(name: str, folder: Path) -> dict[str, float]:
    """Planning seconds per demonstration and replay speed (simulated / wall seconds)."""
    scene = load_scene(SAMPLES / name)
    run = RunFolder(folder / name)
    run.start(scene.root)
    pipeline = Pipeline(PluginManager.discover())
    for stage in ("calibrator", "tracker", "reconstructor", "segmenter"):
        pipeline.run_stage(stage, scene, run)
    planning_s = _timed_stage(pipeline, "planner", scene, run) / len(scene.demonstrations)
    replay_s = _timed_stage(pipeline, "executor", scene, run)
    simulated_s = sum(
        float(ReplayResult.load(run.replay_path(demo)).path.times_s[-1])
        for demo in scene.demonstrations
    )
    operations = sum(
        len(Plan.load(run.plan_path(demo)).operations) for demo in scene.demonstrations
    )
    return {
        "planning_s_per_demo": planning_s,
        "replay_x_real_time": simulated_s / replay_s,
        "operations": operations,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", default=SCENES, choices=SCENES)
    arguments = parser.parse_args()
    figures = {}
    with tempfile.TemporaryDirectory() as folder:
        for name in arguments.scenes:
            figures[name] = measure(name, Path(folder))
    print(f"{'scene':<28} {'planning s/demo':>16} {'replay x real time':>19}")
    for name, row in figures.items():
        mark = "" if row["planning_s_per_demo"] <= PLANNING_TARGET_S else "  (over 2 s)"
        print(
            f"{name:<28} {row['planning_s_per_demo']:>16.2f} {row['replay_x_real_time']:>19.1f}"
            + mark
        )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
