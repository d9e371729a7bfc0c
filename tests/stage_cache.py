"""A content-addressed cache of stage outputs, shared by the tests and by test sessions.

An entry is a run folder holding a scene's outputs of a sequence of stages, each with a chosen
implementation. It is named by a hash of the scene's files, its folder, the stages and their
choices, the sources under workbench/ and plugins/ and the versions of the packages the numbers
depend on: any change to one of them names a new entry, so a stale one is never read. An entry
extends the entry of its stages but the last (the reconstruction is shared by every replay of
a scene). It is built in a temporary folder and renamed into place whole, under a lock, so
parallel sessions share it; entries unused for a day are removed.

The cache lives in $WORKBENCH_TEST_CACHE, by default `workbench-test-cache` in the system's
temporary folder; removing it is always safe (the next session starts cold).
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import json
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path

from workbench.framework.pipeline import Pipeline, StageChoice
from workbench.framework.plugins import PluginManager
from workbench.framework.runfolder import RunFolder
from workbench.scene import Scene

REPO = Path(__file__).resolve().parents[1]
CODE = ("workbench", "plugins")
PACKAGES = ("numpy", "scipy", "opencv-python-headless", "filterpy", "pybullet", "trimesh")
UNUSED_S = 24 * 3600  # entries unused this long are removed
PERCEPTION = ("calibrator", "tracker", "reconstructor")


def cache_root() -> Path:
    """Where the entries live: $WORKBENCH_TEST_CACHE, or a folder in the temporary folder."""
    configured = os.environ.get("WORKBENCH_TEST_CACHE")
    return Path(configured) if configured else Path(tempfile.gettempdir()) / "workbench-test-cache"


def tree_digest(roots: Sequence[Path]) -> str:
    """A hash of every file under `roots`: its path relative to its root and its bytes."""
    digest = hashlib.sha256()
    for root in roots:
        for path in sorted(root.rglob("*")):
            if not path.is_file() or "__pycache__" in path.parts:
                continue
            digest.update(str(path.relative_to(root)).encode() + b"\0")
            digest.update(path.read_bytes())
    return digest.hexdigest()


@functools.cache
def code_digest() -> str:
    """A hash of the pipeline's code: the core's and the default plugins' sources and data, the
    Python and package versions."""
    versions = {package: metadata.version(package) for package in PACKAGES}
    sources = tree_digest([REPO / folder for folder in CODE])
    return hashlib.sha256(json.dumps([sys.version, versions, sources]).encode()).hexdigest()


@functools.cache
def scene_digest(root: Path) -> str:
    """A hash of a scene folder's files and of where it is (run folders record its path)."""
    return hashlib.sha256(f"{root.resolve()}\0{tree_digest([root])}".encode()).hexdigest()


def entry_key(scene: Scene, stages: Sequence[str], choices: Mapping[str, str]) -> str:
    """The name of the entry holding `stages` of `scene` run with `choices` (stage: name)."""
    chosen = [[stage, choices.get(stage)] for stage in stages]
    text = json.dumps([code_digest(), scene_digest(scene.root), chosen])
    return hashlib.sha256(text.encode()).hexdigest()[:24]


@contextmanager
def _locked(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on `path` (made if missing) for the block."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


class StageCache:
    """Run folders of scenes taken through stages, each made once however many sessions and
    tests ask for it."""

    def __init__(self, root: Path | None = None) -> None:
        self.root = root or cache_root()
        self._pruned = False

    def run(self, scene: Scene, stages: Sequence[str], choices: Mapping[str, str]) -> Path:
        """The entry (a run folder: read it, never write to it) with `stages` of `scene` run in
        order, each by its implementation in `choices` (stage: name) or the default."""
        self._prune()
        folder = self.root / entry_key(scene, stages, choices)
        if not (folder / "run.json").is_file():
            with _locked(folder.with_suffix(".lock")):
                if not (folder / "run.json").is_file():
                    self._build(scene, stages, choices, folder)
        os.utime(folder)
        return folder

    def _build(
        self, scene: Scene, stages: Sequence[str], choices: Mapping[str, str], folder: Path
    ) -> None:
        """Make the entry `folder` from the entry of all stages but the last."""
        work = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=self.root))
        try:
            run = RunFolder(work / "run")
            if len(stages) > 1:
                shutil.copytree(self.run(scene, stages[:-1], choices), run.root)
            else:
                run.start(scene.root)
            named = {stage: StageChoice(name) for stage, name in choices.items()}
            Pipeline(PluginManager.discover(), named).run_stage(stages[-1], scene, run)
            shutil.rmtree(folder, ignore_errors=True)  # an entry's rest, never a whole one
            os.replace(run.root, folder)
        finally:
            shutil.rmtree(work, ignore_errors=True)

    def _prune(self) -> None:
        """Remove the entries (and builds left by a stopped session) unused for a day, once."""
        if self._pruned or not self.root.is_dir():
            return
        self._pruned = True
        cutoff = time.time() - UNUSED_S
        for entry in self.root.iterdir():
            if entry.is_dir() and entry.stat().st_mtime < cutoff:
                with _locked(entry.with_suffix(".lock")):
                    shutil.rmtree(entry, ignore_errors=True)
                entry.with_suffix(".lock").unlink(missing_ok=True)
