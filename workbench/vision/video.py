"""Video sources: a video file OpenCV can decode, or a folder of PNG frames.

Frames come out as RGB uint8 arrays of shape (height, width, 3). Other sources (a camera
driver, another container) plug in through the `workbench_open_video` hook.
"""

from __future__ import annotations

import os
import queue
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from workbench.errors import SceneError

VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".m4v")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


class VideoSource(Protocol):
    """A finite sequence of RGB frames of one camera."""

    path: Path
    frame_count: int
    size_px: tuple[int, int]  # (width, height)

    def frames(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]:
        """Yield the RGB frames start..stop-1 in order."""
        ...


def decoder_threads() -> int:
    """Threads a video is decoded on: every core this process may use but one, which is left
    to the work the frames go to (docs/vision.md, Speed)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, (cores or 1) - 1)


@dataclass
class VideoFile:
    """A video file decoded by OpenCV; `threads` 0 lets OpenCV's FFmpeg decoder use a
    thread per core."""

    path: Path
    frame_count: int
    size_px: tuple[int, int]
    threads: int = field(default_factory=decoder_threads)

    @classmethod
    def open(cls, path: Path) -> VideoFile:
        """Probe a video file; raises SceneError when OpenCV cannot read it."""
        capture = cv2.VideoCapture(str(path))
        try:
            if not capture.isOpened():
                raise SceneError(path, "OpenCV cannot open this video")
            count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
            size = (
                int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
                int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
            )
        finally:
            capture.release()
        if count <= 0 or min(size) <= 0:
            raise SceneError(path, "the video has no frames")
        return cls(path, count, size)

    def frames(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]:
        """Decode frames start..stop-1; a frame that fails to decode raises SceneError."""
        stop = self.frame_count if stop is None else stop
        capture = cv2.VideoCapture(
            str(self.path), cv2.CAP_ANY, [cv2.CAP_PROP_N_THREADS, self.threads]
        )
        try:
            if start:
                capture.set(cv2.CAP_PROP_POS_FRAMES, start)
            for index in range(start, stop):
                ok, frame = capture.read()
                if not ok:
                    raise SceneError(
                        self.path, f"frame {index} of {self.frame_count} cannot be read"
                    )
                yield cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
        finally:
            capture.release()


@dataclass
class PngFolder:
    """A folder of PNG frames whose names are their frame indices (e.g. 000012.png)."""

    path: Path
    frame_count: int
    size_px: tuple[int, int]
    files: list[Path]

    @classmethod
    def open(cls, path: Path) -> PngFolder:
        """Index a PNG folder; frame numbers must run 0, 1, 2, ... without gaps."""
        files = sorted(path.glob("*.png"), key=lambda file: _frame_number(path, file))
        if not files:
            raise SceneError(path, "expected PNG frames named by frame index, found none")
        numbers = [_frame_number(path, file) for file in files]
        if numbers != list(range(len(files))):
            missing = sorted(set(range(numbers[-1] + 1)) - set(numbers))
            raise SceneError(
                path, f"frame numbers must run from 0 without gaps; missing {missing[:5]}"
            )
        first = _read_png(files[0])
        size = (first.shape[1], first.shape[0])
        for file in files[1:]:
            if _png_size(file) != size:
                width, height = _png_size(file)
                raise SceneError(
                    file,
                    f"expected {size[0]}x{size[1]} px as the folder's first frame, "
                    f"found {width}x{height} px: every frame of a video has one size",
                )
        return cls(path, len(files), size, files)

    def frames(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]:
        """Read frames start..stop-1."""
        for file in self.files[start:stop]:
            yield _read_png(file)


def _frame_number(folder: Path, file: Path) -> int:
    if not file.stem.isdigit():
        raise SceneError(folder, f"PNG frame names must be frame indices, found '{file.name}'")
    return int(file.stem)


def _png_size(file: Path) -> tuple[int, int]:
    """A PNG's (width, height) from its header, without decoding it."""
    with file.open("rb") as stream:
        header = stream.read(24)
    if len(header) < 24 or header[:8] != PNG_SIGNATURE or header[12:16] != b"IHDR":
        raise SceneError(file, "not a readable PNG image")
    return int.from_bytes(header[16:20], "big"), int.from_bytes(header[20:24], "big")


def _read_png(file: Path) -> np.ndarray:
    image = cv2.imread(str(file), cv2.IMREAD_COLOR)
    if image is None:
        raise SceneError(file, "not a readable PNG image")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def prefetched(frames: Iterable[np.ndarray], depth: int = 8) -> Iterator[np.ndarray]:
    """Yield `frames` in order while a background thread reads up to `depth` frames ahead.

    Decoding releases the GIL, so it overlaps the caller's work on the frames before; an error
    raised while reading is raised here, at the frame where it happened.
    """
    buffer: queue.Queue = queue.Queue(maxsize=depth)
    stopped = threading.Event()
    end = object()

    def offer(item: object) -> bool:
        while not stopped.is_set():
            try:
                buffer.put(item, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def read() -> None:
        source = iter(frames)
        try:
            for frame in source:
                if not offer(frame):
                    return
            offer(end)
        except Exception as error:  # handed to the consumer, raised there
            offer(error)
        finally:
            getattr(source, "close", lambda: None)()

    reader = threading.Thread(target=read, name="frame-reader", daemon=True)
    reader.start()
    try:
        while (item := buffer.get()) is not end:
            if isinstance(item, Exception):
                raise item
            yield item
    finally:
        stopped.set()
        reader.join()


def open_video_file_or_folder(path: Path) -> VideoSource | None:
    """Open `path` as a PNG folder or a video file; None when it is neither."""
    if path.is_dir():
        return PngFolder.open(path)
    if path.is_file() and path.suffix.lower() in VIDEO_SUFFIXES:
        return VideoFile.open(path)
    return None


def camera_videos(folder: Path, camera: str) -> list[Path]:
    """The recordings of `camera` in `folder` that exist: `<camera>/`, `<camera>.<video
    suffix>` (one, in a well-formed recording)."""
    candidates = [folder / camera] + [folder / f"{camera}{suffix}" for suffix in VIDEO_SUFFIXES]
    return [candidate for candidate in candidates if candidate.exists()]
