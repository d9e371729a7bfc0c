"""The run folder: where each stage's output lives, and run.json, the record of the run."""

from __future__ import annotations

import datetime
import importlib.metadata
import platform
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workbench.errors import DataFileError
from workbench.io import read_json, write_json

RECORDED_PACKAGES = (
    "numpy",
    "scipy",
    "opencv-python-headless",
    "filterpy",
    "pybullet",
    "trimesh",
    "pluggy",
    "marimo",
)

CONTENT_HASH = "content_hash"


def package_versions() -> dict[str, str]:
    """Versions of Python, the workbench and its main dependencies."""
    versions = {"python": platform.python_version()}
    for name in ("teach-workbench", *RECORDED_PACKAGES):
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def run_file(name: str) -> property:
    """A property of a `RunFolder`: the path of `name` in the run folder."""
    return property(lambda run: run.root / name, doc=f"The run's `{name}`.")


@dataclass(frozen=True)
class RunFolder:
    """Paths of one run's files (see docs/run-format.md) and its run.json record."""

    root: Path

    record_path = run_file("run.json")
    calibration_path = run_file("calibration.json")
    segments_path = run_file("segments.json")
    bundle_path = run_file("bundle.json")
    summary_path = run_file("summary.json")
    report_dir = run_file("report")

    def files(self, name: str) -> list[Path]:
        """The existing files called `name` (the stage table's names: "<demo>/x" is one file
        per demonstration folder, "x_<robot>.csv" one per robot)."""
        pattern = name.replace("<demo>/", "*/").replace("<robot>", "*")
        return sorted(path for path in self.root.glob(pattern) if path.is_file())

    def remove_outputs(self, stages: dict[str, tuple[str, ...]]) -> list[Path]:
        """Delete the files these stages wrote (`stages`: stage -> file names), the summary and
        the report, and drop the stages and the content hash (the run is no longer one whole
        run) from run.json; returns what was removed."""
        removed = [path for names in stages.values() for name in names for path in self.files(name)]
        removed += [path for path in (self.summary_path, self.report_dir) if path.exists()]
        for path in removed:
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink()
        record = self.read_record()
        if record["stages"].keys() & stages.keys() or CONTENT_HASH in record:
            for stage in stages:
                record["stages"].pop(stage, None)
            record.pop(CONTENT_HASH, None)
            write_json(self.record_path, record)
        return removed

    def demo_path(self, demo: str, file: str) -> Path:
        """A per-demonstration file: tracks.npz, markers.csv or poses.csv."""
        return self.root / demo / file

    def plan_path(self, demo: str) -> Path:
        return self.root / demo / "plan.json"

    def program_path(self, demo: str) -> Path:
        return self.root / demo / "program.json"

    def replay_path(self, demo: str) -> Path:
        return self.root / demo / "replay.json"

    def read_record(self) -> dict[str, Any]:
        """run.json, or a new record when the run has none yet."""
        if not self.record_path.exists():
            return {"stages": {}}
        return read_json(self.record_path)

    def start(self, scene_root: Path) -> None:
        """Begin a run of the scene: run.json with the scene, time and package versions."""
        record = self.read_record()
        record.update(
            scene=str(scene_root),
            started=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            versions=package_versions(),
        )
        write_json(self.record_path, record)

    def record_stage(
        self,
        stage: str,
        name: str,
        parameters: dict[str, Any],
        seconds: float,
        figures: dict[str, Any],
    ) -> None:
        """Add a finished stage to run.json: which implementation, its parameters, its time."""
        record = self.read_record()
        record["stages"][stage] = {
            "name": name,
            "parameters": parameters,
            "seconds": round(seconds, 3),
            "figures": figures,
        }
        write_json(self.record_path, record)

    def record_content_hash(self, digest: str) -> None:
        """Record the content hash of a whole run (framework/content.py) in run.json."""
        write_json(self.record_path, self.read_record() | {CONTENT_HASH: digest})

    def content_hash(self) -> str | None:
        """The content hash run.json records: None unless the folder holds one whole run."""
        return self.read_record().get(CONTENT_HASH)

    def scene_root(self) -> Path:
        """The scene this run was made from, as run.json records it."""
        record = self.read_record()
        if "scene" not in record:
            raise DataFileError(
                f"{self.record_path}: no scene recorded; run "
                "`workbench track SCENE --out RUN` or `workbench run` first"
            )
        return Path(record["scene"])
