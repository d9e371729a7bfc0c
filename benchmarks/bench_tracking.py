"""Tracking benchmark: the kalman-blob tracker against frame-wide detection, and decoding.

In one run, on one camera of a shipped demonstration:
- tracking throughput on frames held in memory, against a baseline that detects every
  marker frame-wide in every frame (target ratio >= 5);
- whole tracking including video decoding, against decoding alone (target ratio >= 0.5):
  decoding as the workbench decodes (a core left to the tracker), and decoding with a thread
  per core, as OpenCV would by default.
Prints a table and one JSON line.

    python benchmarks/bench_tracking.py [--scene sample_data/push_pick_push]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from report_table import report
from timing import best_time

from workbench.scene import load_scene
from workbench.vision.blobs import ColourMatch, find_blobs, hsv_from_rgb
from workbench.vision.video import VideoFile
from workbench_plugins.kalman_blob import KalmanBlobTracker


def detect_frame_wide(frames, colours: list[ColourMatch]) -> list:
    """The baseline: every marker searched in the whole of every frame."""
    found = []
    for frame in frames:
        hsv = hsv_from_rgb(frame)
        found.append([(find_blobs(hsv, colour) or [None])[0] for colour in colours])
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", type=Path, default=Path("sample_data/push_pick_push"))
    parser.add_argument("--camera", default=None)
    parser.add_argument("--repeat", type=int, default=3)
    arguments = parser.parse_args()

    scene = load_scene(arguments.scene)
    recording = next(iter(scene.demonstrations.values()))
    camera = arguments.camera or scene.camera_names[0]
    video = recording.videos[camera]
    if not isinstance(video, VideoFile):
        parser.error(f"{video.path} is not a video file: the benchmark times its decoding")
    markers = [*scene.object.markers, *scene.hand_markers]
    tracker = KalmanBlobTracker()
    colours = [tracker.settings.colour_match(marker.color_rgb) for marker in markers]
    frames = list(video.frames())
    count = len(frames)

    def track(source) -> None:
        tracker.track_video(source, markers, count)

    tracking = best_time(lambda: track(frames), arguments.repeat)
    baseline = best_time(lambda: detect_frame_wide(frames, colours), arguments.repeat)
    decoding = best_time(lambda: sum(1 for _ in video.frames()), arguments.repeat)
    per_core = replace(video, threads=0)
    decoding_per_core = best_time(lambda: sum(1 for _ in per_core.frames()), arguments.repeat)
    whole = best_time(lambda: track(video.frames()), arguments.repeat)

    figures = {
        "frames": count,
        "markers": len(markers),
        "tracking_fps": count / tracking,
        "baseline_fps": count / baseline,
        "speedup_vs_frame_wide": baseline / tracking,
        "decode_fps": count / decoding,
        "decode_thread_per_core_fps": count / decoding_per_core,
        "tracking_with_decode_fps": count / whole,
        "with_decode_vs_decode_alone": decoding / whole,
        "with_decode_vs_decode_thread_per_core": decoding_per_core / whole,
    }
    report(
        "tracking",
        figures,
        f"{count} frames x {len(markers)} markers, {video.size_px[0]}x{video.size_px[1]}, "
        f"{arguments.scene.name}/{recording.name}/{camera}",
        f"tracking in memory   {figures['tracking_fps']:8.1f} frames/s",
        f"frame-wide baseline  {figures['baseline_fps']:8.1f} frames/s   ratio "
        f"{figures['speedup_vs_frame_wide']:.2f} (target >= 5)",
        f"decode alone         {figures['decode_fps']:8.1f} frames/s",
        f"  a thread per core  {figures['decode_thread_per_core_fps']:8.1f} frames/s",
        f"decode + tracking    {figures['tracking_with_decode_fps']:8.1f} frames/s   ratio "
        f"{figures['with_decode_vs_decode_alone']:.2f} (target >= 0.5); "
        f"{figures['with_decode_vs_decode_thread_per_core']:.2f} against a thread per core",
    )


if __name__ == "__main__":
    main()
