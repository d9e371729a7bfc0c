"""The stage table: every stage of the pipeline, declared once.

Per stage: its name, its registration hook (whose docstring in hookspecs.py is the stage's
contract), the command that runs it alone, the run-folder files it reads and writes, the
extra inputs an implementation may ask for, its default implementation, the work that runs
it (the name of its function in work.py, which the pipeline imports: the table itself stays
cheap to import) and the headline its figures make in the summary. The pipeline, the command
line, the plugin manager, the summary and the notebooks read this table: adding a stage is
one entry here plus its hook.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

Figures = dict[str, Any]
DEMO = "<demo>/"  # a file name starting so is one per demonstration: RUN/<demo>/...
ROBOT = "<robot>"  # a file name holding it is one per robot that moves: ..._<robot>.csv


@dataclass(frozen=True)
class StageEntry:
    """One stage: `command` runs it alone, `method` is what its implementations' objects
    have (contract: the hook's docstring). `reads` and `writes` are run-folder file names
    (DEMO-prefixed: one per demonstration); a stage reading no run-folder file starts from the
    scene folder. `extra_inputs` are those an implementation may declare it takes."""

    name: str
    command: str
    method: str
    default: str
    reads: tuple[str, ...]
    writes: tuple[str, ...]
    work: str
    headline: Callable[[Figures], str]
    extra_inputs: tuple[str, ...] = ()

    @property
    def hook(self) -> str:
        """The registration hook's name, e.g. workbench_trackers."""
        return f"workbench_{self.name}s"

    @property
    def from_scene(self) -> bool:
        """Whether the stage starts from the scene folder alone."""
        return not self.reads


def _per_demo(line: Callable[[Any], str]) -> Callable[[Figures], str]:
    return lambda figures: "; ".join(f"{demo}: {line(value)}" for demo, value in figures.items())


def _calibration(figures: Mapping[str, Any]) -> str:
    rms = list(figures["reprojection_rms_px"].values())
    loo = figures["leave_one_out_rms_mm"]
    held_out = "not measured" if loo is None else f"{loo:.2f} mm"
    return f"reprojection {min(rms):.2f}-{max(rms):.2f} px, leave-one-out {held_out}"


def _bundle(figures: Mapping[str, Any]) -> str:
    members = figures["members"]
    if figures["selected"] is not None:
        return f"selected {figures['selected']} of {len(members)}"
    reasons = "; ".join(f"{demo}: {member['reason']}" for demo, member in members.items())
    return (
        f"no single robot can follow any of the {len(members)} members, none selected ({reasons})"
    )


def _plan(figures: Mapping[str, Any]) -> str:
    choice = " (the bundle's choice)" if figures.get("selected") else ""
    return f"{', '.join(figures['operations'])} ({figures['duration_s']:.0f} s){choice}"


def _replay(figures: Mapping[str, Any]) -> str:
    goal = figures.get("truth_goal") or figures["reconstructed_goal"]
    which = "true" if "truth_goal" in figures else "reconstructed"
    followed = [mm for mm in figures["path_deviation_mm"].values() if mm is not None]
    path = (
        f"path within {max(followed):.1f} mm (mean per segment)"
        if followed
        else "no operation follows a demonstrated segment"
    )
    events = f", events: {', '.join(figures['events'])}" if figures["events"] else ""
    short = figures.get("shortfalls")  # absent from figures recorded before shortfalls
    shortfalls = f"; short of the demonstration: {'; '.join(short)}" if short else ""
    return (
        f"{goal['position_mm']:.1f} mm, {goal['orientation_deg']:.1f} deg from the {which} goal; "
        f"{path}{events}{shortfalls}"
    )


STAGE_TABLE: tuple[StageEntry, ...] = (
    StageEntry(
        "tracker",
        "track",
        "track",
        "kalman-blob",
        reads=(),
        writes=(f"{DEMO}tracks.npz",),
        work="track",
        extra_inputs=("other_colours",),
        headline=_per_demo(
            lambda d: f"{d['frames']} frames, markers seen {100 * d['visible_fraction']:.0f}%"
        ),
    ),
    StageEntry(
        "calibrator",
        "calibrate",
        "calibrate",
        "dlt",
        reads=(),
        writes=("calibration.json",),
        work="calibrate",
        headline=_calibration,
    ),
    StageEntry(
        "reconstructor",
        "reconstruct",
        "reconstruct",
        "triangulate-kabsch",
        reads=("calibration.json", f"{DEMO}tracks.npz"),
        writes=(f"{DEMO}markers.csv", f"{DEMO}poses.csv"),
        work="reconstruct",
        headline=_per_demo(lambda d: f"{100 * d['valid_pose_fraction']:.0f}% of frames posed"),
    ),
    StageEntry(
        "segmenter",
        "segment",
        "segment",
        "hough-plane",
        reads=(f"{DEMO}poses.csv",),
        writes=("segments.json",),
        work="segment",
        headline=_per_demo(", ".join),
    ),
    StageEntry(
        "bundle_selector",
        "bundle",
        "select",
        "energy",
        reads=("calibration.json", f"{DEMO}poses.csv", f"{DEMO}markers.csv"),
        writes=("bundle.json",),
        work="select",
        headline=_bundle,
        extra_inputs=("markers",),
    ),
    StageEntry(
        "planner",
        "plan",
        "plan",
        "pick-push",
        reads=(
            "calibration.json",
            "segments.json",
            "bundle.json",
            f"{DEMO}poses.csv",
            f"{DEMO}markers.csv",
        ),
        writes=(
            f"{DEMO}plan.json",
            f"{DEMO}program.json",
            f"{DEMO}program.txt",
            f"{DEMO}trajectory_{ROBOT}.csv",
            f"{DEMO}joint_trajectory_{ROBOT}.yaml",
            f"{DEMO}rosbag2/metadata.yaml",
            f"{DEMO}rosbag2/rosbag2.db3",
        ),
        work="plan",
        headline=_per_demo(_plan),
        extra_inputs=("markers", "bundle"),
    ),
    StageEntry(
        "executor",
        "replay",
        "execute",
        "pybullet",
        reads=("segments.json", f"{DEMO}plan.json", f"{DEMO}poses.csv"),
        writes=(
            f"{DEMO}replay.json",
            f"{DEMO}replay_poses.csv",
            f"{DEMO}replay_frames.npz",
            f"{DEMO}replay_trajectory_{ROBOT}.csv",
        ),
        work="execute",
        headline=_per_demo(_replay),
    ),
)
"""The stages in pipeline order."""

STAGES: tuple[str, ...] = tuple(entry.name for entry in STAGE_TABLE)
DEFAULT_NAMES: dict[str, str] = {entry.name: entry.default for entry in STAGE_TABLE}
ENTRIES: dict[str, StageEntry] = {entry.name: entry for entry in STAGE_TABLE}


def downstream(stage: str) -> tuple[str, ...]:
    """The stages after `stage` that read its outputs, directly or through another stage's:
    the ones a re-run of `stage` makes stale."""
    stale: list[str] = []
    produced = set(ENTRIES[stage].writes)
    for entry in STAGE_TABLE[STAGES.index(stage) + 1 :]:
        if produced & set(entry.reads):
            stale.append(entry.name)
            produced |= set(entry.writes)
    return tuple(stale)
