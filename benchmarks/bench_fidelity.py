"""Teaching fidelity on demonstrations nobody tuned for: seeded random demonstrations
(`workbench simulate --random`), each taken from its videos through the whole pipeline, the
replay's final pose graded against the true goal.

Run twice per demonstration: with the carton starting where the scene's truth puts it, and
with it starting at the reconstructed pose, as if no truth existed (a copy of the scene
without truth/<demo>/poses.csv; the true goal is read from the original). Each run's plan is
replayed three ways: with the feedback seeing what the cameras would ("vision", the
executor's `feedback_sensing`), seeing the simulator's exact pose ("exact") and with every
feedback off ("open loop"). Reports, per start and replay, the distribution of the final
error (median, 95th percentile, worst with its seed), the toppled cartons (the face it rests
on is not the true goal's), the contact or grasp lost, the demonstrations refused (with the
stage and the reason) and those failing otherwise. Targets (issue 17), with vision: every
accepted demonstration within 5 mm and 3 deg of the true goal; the 95th percentile within
3 mm and 2 deg; no carton toppled or dropped; at most 1 refusal in 30.

Renders are cached in CACHE (default ~/.cache/workbench/fidelity) and reused while their
recipes are unchanged; runs are redone each time.

    python benchmarks/bench_fidelity.py [--count 30] [--seed 1000] [--cache DIR]
        [--size 480x312] [--shadows] [--jobs 2] [--json FILE]
        [--sweep executor.NAME=V1,V2,...]

With `--sweep`, each plan is replayed once per value of the swept executor settings instead
(vision feedback, the carton started at the truth): the calibration sweep of the executor's
parameters, made on a family of its own (another `--seed`, another `--cache`), never on the
benchmark's.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from workbench.geometry import matrix_from_pose, tilt_deg
from workbench.grading.truth import load_true_poses
from workbench.model import GoalError, PosePath
from workbench.simulation.families import render_family

DEMO = "demo"
STARTS = ("truth", "reconstruction")
REPLAYS = {
    "vision": ("--set", "executor.feedback_sensing=vision"),
    "exact": ("--set", "executor.feedback_sensing=exact"),
    "open loop": tuple(
        word
        for feedback in ("feedback", "regrasp_feedback", "carry_feedback")
        for word in ("--set", f"executor.{feedback}=false")
    ),
}
TARGETS = {"every_mm": 5.0, "every_deg": 3.0, "p95_mm": 3.0, "p95_deg": 2.0}
TOPPLED_DEG = 45.0  # the carton's up axis this far from the true goal's: another face down


def workbench(*words: str) -> tuple[int, str]:
    """The workbench command; its exit status and its lines of errors and notes."""
    command = [sys.executable, "-m", "workbench.framework.cli", *words]
    result = subprocess.run(command, capture_output=True, text=True)
    errors = [line for line in result.stderr.splitlines() if line.startswith("workbench: ")]
    return result.returncode, " ".join(errors)


def fresh(out: Path) -> Path:
    shutil.rmtree(out, ignore_errors=True)
    shutil.rmtree(out.with_name(out.name + ".failed"), ignore_errors=True)
    return out


def without_true_start(scene: Path, copy: Path) -> Path:
    """The scene without truth/<demo>/poses.csv (the executor then starts the carton at the
    reconstructed pose); videos linked, not copied."""
    shutil.rmtree(copy, ignore_errors=True)
    shutil.copytree(scene, copy, copy_function=_link, ignore=shutil.ignore_patterns("poses.csv"))
    return copy


def _link(source: str, target: str) -> None:
    Path(target).symlink_to(Path(source).resolve())


def graded(scene: Path, run: Path) -> dict[str, object]:
    """The replay's final pose against the true goal, toppling and lost contact."""
    true = load_true_poses(scene, DEMO)
    replayed = PosePath.load(run / DEMO / "replay_poses.csv")
    T_final = matrix_from_pose(replayed.positions_m[-1], replayed.quaternions_xyzw[-1])
    error = GoalError.of_final("truth", T_final, true)
    last = int(np.flatnonzero(true.valid)[-1])
    T_goal = matrix_from_pose(true.positions_m[last], true.quaternions_xyzw[last])
    tilt = tilt_deg(T_final[:3, :3], T_goal[:3, :3])
    replay = json.loads((run / DEMO / "replay.json").read_text(encoding="utf-8"))
    events = sorted({event["kind"] for event in replay["events"]})
    return {
        "position_mm": round(error.position_error_m * 1000, 2),
        "orientation_deg": round(error.orientation_error_deg, 2),
        "toppled": tilt > TOPPLED_DEG,
        "dropped": "contact lost" in events or "off the table" in events,
        "events": events,
    }


def refusal(message: str) -> str | None:
    """The stage and reason of a planning refusal, None for another failure."""
    planning = ("planner '", "bundle_selector '")
    return message if any(stage in message for stage in planning) else None


def measure(
    scenes: list[Path],
    cache: Path,
    start: str,
    jobs: int,
    replays: dict[str, tuple[str, ...]] = REPLAYS,
) -> dict[str, list[dict]]:
    """Each scene through the pipeline, then its plan replayed each way of `replays`; `jobs`
    scenes at a time (each in its own processes)."""
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        per_scene = list(
            pool.map(lambda scene: measure_scene(scene, cache, start, replays), scenes)
        )
    return {replay: [rows[replay] for rows in per_scene] for replay in replays}


def sweep_replays(sweeps: list[str]) -> dict[str, tuple[str, ...]]:
    """Replays with vision feedback, one per value of each swept setting ('NAME=V1,V2,...',
    an executor setting), the others at their defaults."""
    replays = {}
    for sweep in sweeps:
        name, _, values = sweep.partition("=")
        if not name.startswith("executor.") or not values:
            raise SystemExit(f"--sweep {sweep!r}: expected executor.NAME=V1,V2,...")
        for value in values.split(","):
            replays[f"{name}={value}"] = (*REPLAYS["vision"], "--set", f"{name}={value}")
    return replays


def measure_scene(
    scene: Path, cache: Path, start: str, replays: dict[str, tuple[str, ...]]
) -> dict[str, dict[str, object]]:
    runs = cache / f"runs-{start}"
    source = scene if start == "truth" else without_true_start(scene, runs / "scenes" / scene.name)
    planned = fresh(runs / scene.name)
    status, message = workbench("run", str(source), "--out", str(planned), "--no-report")
    rows = {}
    for replay, options in replays.items():
        row: dict[str, object] = {"scene": scene.name}
        if status == 0:
            out = fresh(runs / f"{scene.name}-{replay.replace(' ', '-').replace('=', '-')}")
            shutil.copytree(planned, out)
            replayed, problem = workbench("replay", str(out), *options)
            row |= graded(scene, out) if replayed == 0 else {"failed": problem}
        else:
            row["refused" if refusal(message) else "failed"] = message
        print(f"  {start:<14} {replay:<9} {scene.name:<12} {_line(row)}", flush=True)
        rows[replay] = row
    return rows


def _line(row: dict[str, object]) -> str:
    if "position_mm" in row:
        flags = [flag for flag in ("toppled", "dropped") if row[flag]]
        return f"{row['position_mm']:7.2f} mm {row['orientation_deg']:6.2f} deg {' '.join(flags)}"
    return (
        f"{'refused' if 'refused' in row else 'FAILED'}: {row.get('refused') or row.get('failed')}"
    )


def summary(rows: list[dict[str, object]]) -> dict[str, object]:
    graded_rows = [row for row in rows if "position_mm" in row]
    if not graded_rows:
        return {"replayed": 0, "of": len(rows)}
    mm = np.array([row["position_mm"] for row in graded_rows])
    deg = np.array([row["orientation_deg"] for row in graded_rows])
    worst = max(
        graded_rows, key=lambda row: (row["position_mm"] / 5.0) + (row["orientation_deg"] / 3.0)
    )
    return {
        "replayed": len(graded_rows),
        "of": len(rows),
        "median_mm": round(float(np.median(mm)), 2),
        "median_deg": round(float(np.median(deg)), 2),
        "p95_mm": round(float(np.percentile(mm, 95)), 2),
        "p95_deg": round(float(np.percentile(deg, 95)), 2),
        "worst": {key: worst[key] for key in ("scene", "position_mm", "orientation_deg")},
        "within_5mm_3deg": int(np.sum((mm <= 5.0) & (deg <= 3.0))),
        "toppled": sum(bool(row["toppled"]) for row in graded_rows),
        "dropped": sum(bool(row["dropped"]) for row in graded_rows),
        "refused": [row["scene"] for row in rows if "refused" in row],
        "failed": [row["scene"] for row in rows if "failed" in row],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--count", type=int, default=30)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument(
        "--cache", type=Path, default=Path.home() / ".cache" / "workbench" / "fidelity"
    )
    parser.add_argument("--size", default="480x312", help="image size of the renders")
    parser.add_argument("--shadows", action="store_true", help="render shadows (twice as slow)")
    parser.add_argument("--json", type=Path, help="write the rows and the summaries here")
    parser.add_argument("--jobs", type=int, default=1, help="scenes run at a time")
    parser.add_argument(
        "--sweep",
        nargs="+",
        metavar="NAME=V1,V2",
        help="instead of the three replays, replay each plan (carton started at the truth, "
        "vision feedback) once per value of an executor setting, e.g. "
        "executor.feedback_gain=0.2,0.4,0.7",
    )
    parser.add_argument(
        "--summarize",
        type=Path,
        nargs="+",
        metavar="JSON",
        help="print the summaries of the rows of earlier --json files together, running nothing",
    )
    arguments = parser.parse_args()
    if arguments.summarize:
        report(merged_rows(arguments.summarize), arguments.json)
        return
    width, _, height = arguments.size.partition("x")
    overrides = {"video.width": int(width), "video.height": int(height)}
    if not arguments.shadows:
        overrides["lighting.shadow"] = False
    print(f"rendering (or reusing) {arguments.count} random demonstrations in {arguments.cache}")
    scenes = render_family(arguments.cache, arguments.count, arguments.seed, overrides=overrides)
    if arguments.sweep:
        replays = sweep_replays(arguments.sweep)
        results = {"truth": measure(scenes, arguments.cache, "truth", arguments.jobs, replays)}
    else:
        results = {
            start: measure(scenes, arguments.cache, start, arguments.jobs) for start in STARTS
        }
    report(results, arguments.json)


def merged_rows(files: list[Path]) -> dict[str, dict[str, list[dict]]]:
    """The rows of several --json files, per start and replay, in file order."""
    merged: dict[str, dict[str, list[dict]]] = {}
    for file in files:
        for start, replays in json.loads(file.read_text(encoding="utf-8"))["rows"].items():
            for replay, rows in replays.items():
                merged.setdefault(start, {}).setdefault(replay, []).extend(rows)
    return merged


def report(results: dict[str, dict[str, list[dict]]], out: Path | None) -> None:
    """Print the summary of each start and replay (and write everything to `out`)."""
    summaries = {
        start: {replay: summary(rows) for replay, rows in replays.items()}
        for start, replays in results.items()
    }
    for start, replays in summaries.items():
        for replay, figures in replays.items():
            print(f"carton started at the {start}, {replay}: {json.dumps(figures)}")
    print(f"targets: {json.dumps(TARGETS)}; no toppled or dropped carton; at most 1 refusal in 30")
    if out:
        out.write_text(json.dumps({"rows": results, "summaries": summaries}, indent=2))


if __name__ == "__main__":
    main()
