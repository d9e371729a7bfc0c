"""Writing and reading camera recordings: a video file or a folder of PNG frames.

mp4v and MJPG are written by OpenCV; H.264 (`h264`, libx264 in an `.mp4`) by the FFmpeg
executable that the imageio-ffmpeg package ships, since OpenCV's wheels carry no H.264
encoder (their FFmpeg decodes it: every recording is read back by OpenCV)."""

from __future__ import annotations

from collections.abc import Generator, Iterator
from pathlib import Path

import cv2
import numpy as np

SUFFIXES = {"mp4v": ".mp4", "h264": ".mp4", "MJPG": ".avi", "png": ""}


def video_path(folder: Path, camera: str, codec: str) -> Path:
    """Where a camera's recording goes: `cam0.mp4`, `cam0.avi` or the PNG folder `cam0/`."""
    return folder / f"{camera}{SUFFIXES[codec]}"


class FrameWriter:
    """Writes RGB frames to a video file (mp4v, h264, MJPG) or as 000000.png, 000001.png, ...;
    a bitrate (kbit/s, 0: the encoder's default) is passed to the encoder."""

    def __init__(
        self,
        path: Path,
        codec: str,
        fps: float,
        size_px: tuple[int, int],
        quality: int,
        bitrate_kbps: float = 0.0,
    ) -> None:
        self.path = path
        self.codec = codec
        self.count = 0
        self.writer: cv2.VideoWriter | None = None
        self.h264: Generator[None, np.ndarray | None, None] | None = None
        if codec == "png":
            path.mkdir(parents=True, exist_ok=True)
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        if codec == "h264":
            self.h264 = h264_writer(path, fps, size_px, bitrate_kbps)
            return
        fourcc = cv2.VideoWriter_fourcc(*codec)
        if bitrate_kbps > 0:
            bitrate = [cv2.VIDEOWRITER_PROP_BITRATE, round(1000 * bitrate_kbps)]
            self.writer = cv2.VideoWriter(str(path), cv2.CAP_FFMPEG, fourcc, fps, size_px, bitrate)
        else:
            self.writer = cv2.VideoWriter(str(path), fourcc, fps, size_px)
        if not self.writer.isOpened():
            raise RuntimeError(f"OpenCV cannot write {codec} video to {path}")
        if codec == "MJPG":
            self.writer.set(cv2.VIDEOWRITER_PROP_QUALITY, quality)

    def write(self, rgb: np.ndarray) -> None:
        """Append one (H, W, 3) uint8 RGB frame."""
        if self.h264 is not None:
            self.h264.send(np.ascontiguousarray(rgb))
        elif self.writer is None:
            cv2.imwrite(
                str(self.path / f"{self.count:06d}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
            )
        else:
            self.writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        self.count += 1

    def close(self) -> None:
        """Finish the file."""
        if self.writer is not None:
            self.writer.release()
        if self.h264 is not None:
            self.h264.close()


def h264_writer(
    path: Path, fps: float, size_px: tuple[int, int], bitrate_kbps: float
) -> Generator[None, np.ndarray | None, None]:
    """imageio-ffmpeg's frame sink encoding RGB frames with libx264 (yuv420p, any even size
    kept as it is) into `path`, at `bitrate_kbps` (0: libx264's default quality)."""
    import imageio_ffmpeg

    bitrate = f"{bitrate_kbps:g}k" if bitrate_kbps > 0 else None
    sink = imageio_ffmpeg.write_frames(
        str(path),
        size_px,
        fps=fps,
        codec="libx264",
        bitrate=bitrate,
        pix_fmt_out="yuv420p",
        macro_block_size=1,
        ffmpeg_log_level="error",
    )
    sink.send(None)  # start the encoder
    return sink


def read_frames(path: Path) -> Iterator[np.ndarray]:
    """Yield the RGB frames of a video file or of a folder of PNG frames, in order."""
    if path.is_dir():
        for frame_path in sorted(path.glob("*.png"), key=lambda f: int(f.stem)):
            yield cv2.cvtColor(cv2.imread(str(frame_path)), cv2.COLOR_BGR2RGB)
        return
    capture = cv2.VideoCapture(str(path))
    try:
        while True:
            ok, bgr = capture.read()
            if not ok:
                return
            yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    finally:
        capture.release()


def side_by_side(recording: Path, cameras: list[str], frame: int) -> np.ndarray:
    """Frame `frame` of each camera of a recording folder, side by side (RGB)."""
    images = []
    for camera in cameras:
        path = next(p for p in sorted(recording.iterdir()) if p.stem == camera or p.name == camera)
        images.append(next(f for i, f in enumerate(read_frames(path)) if i == frame))
    return np.hstack(images)
