"""Lens benchmark: the `wide_angle` scene (push_pick_push through barrel-distorting lenses,
k1 = -0.3, its second camera started 0.4 frame late) calibrated, tracked and reconstructed
with the lens distortion and the start offsets modelled (the defaults) and without them
(`calibrator.lens_distortion=false`, `calibrator.start_offsets=false`), beside
`push_pick_push` itself; every figure graded against the scene's truth.

Figures per run: each camera's calibration reprojection RMS, the leave-one-out error, the
lens model kept, the second camera's start offset found (frames), and the object's position
and orientation RMS and posed fraction. Targets: with the lens modelled, pose RMS within 1.2x
of push_pick_push's and the offset within 0.1 frame of the truth's. Prints a table and one
JSON line; exits with status 1 when a target is missed.

    python benchmarks/bench_lens.py
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

from workbench.grading.truth import load_demo_truth, reconstruction_errors
from workbench.io import read_json
from workbench.model import Calibration, MarkerPath, PosePath

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "sample_data"
UNMODELLED = ("calibrator.lens_distortion=false", "calibrator.start_offsets=false")
RUNS = (
    ("push_pick_push", "push_pick_push", ()),
    ("wide_angle, modelled", "wide_angle", ()),
    ("wide_angle, plain DLT", "wide_angle", UNMODELLED),
)
POSE_RATIO_TARGET = 1.2
OFFSET_TARGET_FRAMES = 0.1


def workbench(*arguments: str) -> None:
    """Run a `workbench` command; its error, if any, ends the benchmark."""
    command = [str(Path(sys.executable).with_name("workbench")), *arguments]
    finished = subprocess.run(command, capture_output=True, text=True)
    if finished.returncode != 0:
        sys.exit(f"{' '.join(command)} failed:\n{finished.stderr[-2000:]}")


def measured(scene: Path, run: Path, settings: tuple[str, ...]) -> dict[str, object]:
    """Calibrate, track and reconstruct `scene` into `run` with `settings`; its figures."""
    flags = [part for setting in settings for part in ("--set", setting)]
    workbench("calibrate", str(scene), "--out", str(run), *flags)
    workbench("track", str(scene), "--out", str(run))
    workbench("reconstruct", str(run))
    calibration = Calibration.load(run / "calibration.json")
    quality = calibration.quality
    markers = MarkerPath.load(run / "demo" / "markers.csv")
    poses = PosePath.load(run / "demo" / "poses.csv")
    errors = reconstruction_errors(markers, poses, load_demo_truth(scene, "demo"))
    return {
        "reprojection_px": {
            name: round(camera.reprojection_rms_px, 3)
            for name, camera in calibration.cameras.items()
        },
        "leave_one_out_mm": round(quality.leave_one_out_rms_mm, 3),
        "lens_model": quality.lens_model,
        "offset_frames": quality.extras.get("time_offset_frames.cam1"),
        **{name: round(value, 4) for name, value in errors.items()},
    }


def true_offset(scene: Path) -> float:
    cameras = read_json(scene / "truth" / "cameras.json")["cameras"]
    return cameras["cam1"]["start_offset_frames"] - cameras["cam0"]["start_offset_frames"]


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        figures = {
            label: measured(SAMPLES / scene, Path(folder) / str(index), settings)
            for index, (label, scene, settings) in enumerate(RUNS)
        }
    print(
        f"{'run':24} {'reprojection px':>16} {'loo mm':>7} {'lens':>14} {'offset':>7} "
        f"{'pose mm':>8} {'pose deg':>8} {'posed':>6}"
    )
    for label, row in figures.items():
        offset = "-" if row["offset_frames"] is None else f"{row['offset_frames']:.3f}"
        print(
            f"{label:24} {'/'.join(f'{v:.2f}' for v in row['reprojection_px'].values()):>16} "
            f"{row['leave_one_out_mm']:7.2f} {row['lens_model']:>14} {offset:>7} "
            f"{row['position_rms_mm']:8.2f} {row['orientation_rms_deg']:8.2f} "
            f"{100 * row['valid_pose_fraction']:5.1f}%"
        )
    reference, modelled = figures["push_pick_push"], figures["wide_angle, modelled"]
    truth = true_offset(SAMPLES / "wide_angle")
    met = (
        modelled["position_rms_mm"] <= POSE_RATIO_TARGET * reference["position_rms_mm"]
        and modelled["orientation_rms_deg"] <= POSE_RATIO_TARGET * reference["orientation_rms_deg"]
        and abs(modelled["offset_frames"] - truth) <= OFFSET_TARGET_FRAMES
    )
    print(f"true offset {truth} frames; targets {'met' if met else 'missed'}")
    print(json.dumps({"true_offset_frames": truth, "runs": figures, "met": met}))
    if not met:
        sys.exit(1)


if __name__ == "__main__":
    main()
