"""The content hash of a run: what its results depend on, in one SHA-256 digest.

It covers the scene folder's path (which run.json records) and every file in it (relative
path and bytes, through symbolic links), each stage's implementation with its resolved
parameters and the plugin distribution and version providing it, and the workbench's
version. Two runs with the same hash were made from
the same input by the same code and settings; `workbench batch` skips a scene whose complete
run folder records the hash it would make again (docs/batch.md).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import workbench

CHUNK_BYTES = 1 << 20


def scene_files(root: Path) -> Iterator[Path]:
    """Every file under the scene folder, in a fixed order, symbolic links followed."""
    for folder, folders, files in os.walk(root, followlinks=True):
        folders.sort()
        for name in sorted(files):
            yield Path(folder) / name


def _add_file(digest: Any, root: Path, path: Path) -> None:
    relative = path.relative_to(root).as_posix().encode()
    digest.update(len(relative).to_bytes(8, "little") + relative)
    digest.update(path.stat().st_size.to_bytes(8, "little"))
    with path.open("rb") as handle:
        while chunk := handle.read(CHUNK_BYTES):
            digest.update(chunk)


def content_hash(scene_root: Path, stages: Mapping[str, Mapping[str, Any]]) -> str:
    """The hash of a run of the scene folder with `stages` (stage: its name, resolved
    parameters and providing plugin), as "sha256:<hex>"."""
    root = scene_root.resolve()
    settings = {"workbench": workbench.__version__, "scene": str(root), "stages": stages}
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode())
    for path in scene_files(root):
        _add_file(digest, root, path)
    return f"sha256:{digest.hexdigest()}"
