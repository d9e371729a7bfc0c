"""Segmentation benchmark: time per 1000 poses of `hough-plane` and `velocity-breaks`, and
their accuracy, on a synthetic demonstration (tests/paths_synthetic.py) with noise.

The first paper's Hough segmentation took 20 s for one demonstration on a 600 MHz PC; the
target here is <= 50 ms per 1000 poses for `hough-plane`. Prints a table and one JSON line.

    python benchmarks/bench_segmentation.py [--laps 6] [--noise-mm 1.0] [--noise-deg 0.5]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from report_table import report
from timing import best_time

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))

from paths_synthetic import SIZE_M, demo_path, grade, noisy

from workbench_plugins.segmentation import workbench_segmenters

TARGET_MS = {"hough-plane": 50.0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--laps", type=int, default=6, help="173 frames a lap")
    parser.add_argument("--noise-mm", type=float, default=1.0)
    parser.add_argument("--noise-deg", type=float, default=0.5)
    parser.add_argument("--repeat", type=int, default=7)
    arguments = parser.parse_args()

    demo = demo_path(laps=arguments.laps)
    poses = noisy(demo.poses, arguments.noise_mm / 1000, arguments.noise_deg, seed=0, drop=5)
    frames = len(poses.frames)
    figures: dict[str, float | int] = {"poses": frames}
    for implementation in workbench_segmenters():
        segmenter = implementation.create()
        seconds = best_time(lambda s=segmenter: s.segment(poses, SIZE_M), arguments.repeat)
        result = grade(segmenter.segment(poses, SIZE_M), demo.labels, demo.table_plane)
        key = implementation.name.replace("-", "_")
        figures[f"{key}_ms_per_1000_poses"] = 1000 * seconds * 1000 / frames
        figures[f"{key}_label_accuracy"] = result.accuracy
        figures[f"{key}_unmatched_segments"] = len(result.unmatched)
        figures[f"{key}_boundary_error_frames"] = result.boundary_error_frames
        figures[f"{key}_normal_error_deg"] = result.normal_error_deg
        figures[f"{key}_offset_error_mm"] = 1000 * result.offset_error_m
        target = TARGET_MS.get(implementation.name)
        print(
            f"{implementation.name}: {figures[f'{key}_ms_per_1000_poses']:.1f} ms per 1000 poses"
            + (f" (target <= {target:.0f} ms)" if target else "")
            + f"; labels {100 * result.accuracy:.1f}% right, boundaries within "
            f"{result.boundary_error_frames} frames, {len(result.unmatched)} unmatched, plane "
            f"{result.normal_error_deg:.3f} deg / {1000 * result.offset_error_m:.2f} mm off"
        )
    report(
        "segmentation",
        figures,
        f"({frames} poses, {arguments.laps} laps, noise {arguments.noise_mm} mm and "
        f"{arguments.noise_deg} deg per axis, best of {arguments.repeat})",
    )


if __name__ == "__main__":
    main()
