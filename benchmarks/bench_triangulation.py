"""Triangulation benchmark: throughput, and 3D error against OpenCV's cv2.triangulatePoints.

Both triangulate the same noisy pixels: the true marker positions of a shipped scene
projected through its true projection matrices (truth/cameras.json), plus Gaussian noise.
Prints a table and one JSON line.

    python benchmarks/bench_triangulation.py [--scene sample_data/push_pick_push]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
from report_table import report
from timing import best_time

from workbench.grading.truth import load_demo_truth
from workbench.io import read_json
from workbench.vision import dlt


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", type=Path, default=Path("sample_data/push_pick_push"))
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--noise-px", type=float, default=0.5)
    parser.add_argument("--repeat", type=int, default=5)
    arguments = parser.parse_args()

    cameras = read_json(arguments.scene / "truth" / "cameras.json")["cameras"]
    matrices = [np.array(camera["P_ref"]) for camera in list(cameras.values())[:2]]
    dlts = np.stack([dlt.dlt_from_matrix(matrix) for matrix in matrices])
    demo = sorted(path.name for path in (arguments.scene / "demonstrations").iterdir())[0]
    truth = load_demo_truth(arguments.scene, demo).markers_m.reshape(-1, 3)
    generator = np.random.default_rng(0)

    # Throughput on many points spread over the demonstration's bounding box.
    low, high = truth.min(axis=0), truth.max(axis=0)
    many = generator.uniform(low, high, (arguments.points, 3))
    pixels = np.stack([dlt.pixels_from_points(coefficients, many) for coefficients in dlts])
    seconds = best_time(lambda: dlt.points_from_pixels(dlts, pixels), arguments.repeat)
    cv_pixels = [np.ascontiguousarray(p.T) for p in pixels]
    cv_seconds = best_time(lambda: cv2.triangulatePoints(*matrices, *cv_pixels), arguments.repeat)

    # Accuracy on the scene's true marker positions with noisy pixels.
    noisy = np.stack([dlt.pixels_from_points(coefficients, truth) for coefficients in dlts])
    noisy += generator.normal(0.0, arguments.noise_px, noisy.shape)
    ours = dlt.points_from_pixels(dlts, noisy)
    homogeneous = cv2.triangulatePoints(matrices[0], matrices[1], noisy[0].T, noisy[1].T)
    theirs = (homogeneous[:3] / homogeneous[3]).T
    ours_rms = float(np.sqrt(np.mean(np.sum((ours - truth) ** 2, axis=1))))
    theirs_rms = float(np.sqrt(np.mean(np.sum((theirs - truth) ** 2, axis=1))))

    figures = {
        "points_per_s": arguments.points / seconds,
        "opencv_points_per_s": arguments.points / cv_seconds,
        "error_rms_mm": 1000 * ours_rms,
        "opencv_error_rms_mm": 1000 * theirs_rms,
        "error_ratio_vs_opencv": ours_rms / theirs_rms,
        "noise_px": arguments.noise_px,
        "points_graded": len(truth),
    }
    report(
        "triangulation",
        figures,
        f"triangulation: {figures['points_per_s']:,.0f} points/s "
        f"(OpenCV {figures['opencv_points_per_s']:,.0f} points/s; target >= 1,000,000)",
        f"3D error at {arguments.noise_px} px noise: ours {figures['error_rms_mm']:.3f} mm, "
        f"OpenCV {figures['opencv_error_rms_mm']:.3f} mm, ratio "
        f"{figures['error_ratio_vs_opencv']:.3f} (target <= 1.2)",
    )


if __name__ == "__main__":
    main()
