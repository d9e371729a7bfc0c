"""Progress shown on a terminal: a bar redrawn in place, or plain lines when not a terminal."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class TerminalProgress:
    """A Progress that draws `label [#####.....] done/total` on a stream (stderr)."""

    def __init__(self, stream: TextIO | None = None, min_interval_s: float = 0.2) -> None:
        self.stream = stream or sys.stderr
        self.min_interval_s = min_interval_s
        self.interactive = self.stream.isatty()
        self._last_label: str | None = None
        self._last_time = 0.0
        self._last_step = -1

    def __call__(self, label: str, done: int, total: int) -> None:
        now = time.monotonic()
        finished = done >= total
        if label == self._last_label and not finished:
            if self.interactive and now - self._last_time < self.min_interval_s:
                return
            step = 10 * done // max(total, 1)
            if not self.interactive and step == self._last_step:
                return
            self._last_step = step
        self._last_label, self._last_time = label, now
        self._draw(label, done, total, finished)

    def _draw(self, label: str, done: int, total: int, finished: bool) -> None:
        width = 30
        filled = width * done // max(total, 1)
        line = f"{label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}"
        if self.interactive:
            self.stream.write("\r" + line + ("\n" if finished else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
