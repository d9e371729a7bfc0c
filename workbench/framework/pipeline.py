"""The pipeline: run the stages of the stage table in order, each picked by name, each saving
its output in the run folder (the work of each is in work.py).

Re-running one stage removes the outputs of the stages that read its own, directly or through
another (see `table.downstream`), with the summary and the report: a run folder never mixes
the outputs of two runs of a stage. A run into a folder, whole or of one stage, is a
transaction (transaction.py): it lands whole or leaves the folder as it was.

A failure a user can cause, raised inside a stage as a WorkbenchError, becomes one StageError
naming the stage, the implementation and the demonstration; any other exception is a bug and
propagates, noted with the stage and the implementation that raised it.
"""

from __future__ import annotations

import time
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from workbench.errors import (
    DataFileError,
    PluginError,
    SceneError,
    StageError,
    WorkbenchError,
)
from workbench.framework import work
from workbench.framework.content import content_hash
from workbench.framework.plugins import PluginManager
from workbench.framework.runfolder import RunFolder
from workbench.framework.stages import ParameterValue, Progress, StageImplementation, no_progress
from workbench.framework.table import ENTRIES, STAGE_TABLE, STAGES, downstream
from workbench.framework.transaction import run_transaction
from workbench.framework.work import Figures, StageJob, replay
from workbench.io import read_text, write_json
from workbench.model import Program
from workbench.scene import Scene, load_scene


@dataclass
class StageChoice:
    """Which implementation of a stage to use (None: the default) and its parameters."""

    name: str | None = None
    parameters: dict[str, ParameterValue] = field(default_factory=dict)


def load_config(path: Path) -> dict[str, StageChoice]:
    """Read a run configuration: one table per stage with `name` and `parameters`."""
    try:
        settings = tomllib.loads(read_text(path))
    except DataFileError as error:
        raise SceneError(path, str(error).removeprefix(f"{path}: ")) from None
    except tomllib.TOMLDecodeError as error:
        raise SceneError(path, f"not valid TOML ({error})") from None
    choices = {}
    for stage, table in settings.items():
        if stage not in STAGES or not isinstance(table, dict):
            raise SceneError(path, f"expected a table per stage, one of {STAGES}", field=stage)
        name, parameters = table.get("name"), table.get("parameters", {})
        if name is not None and not isinstance(name, str):
            raise SceneError(path, "expected an implementation name", field=f"{stage}.name")
        if not isinstance(parameters, dict):
            raise SceneError(path, "expected a table", field=f"{stage}.parameters")
        choices[stage] = StageChoice(name, parameters)
    return choices


def replay_program(
    executor: Any, program: Path, out: Path, manager: PluginManager, progress: Progress
) -> Figures:
    """Replay a program.json, graded against the demonstration of the run folder holding it
    (RUN/<demo>/program.json); write the result to `out`. The program is checked first, its
    fields (`Program.load`) and against its scene (robots, joint limits and names): nothing is
    simulated or written for a program that does not fit."""
    from workbench.exports.replay import check_joint_names
    from workbench.robotics.joint_limits import check_program_for_scene

    loaded = Program.load(program)
    loaded.check_scene_folder(program)
    demo, plan = loaded.demo, loaded.plan
    scene = load_scene(loaded.scene_root, open_video=manager.open_video)
    check_program_for_scene(loaded, program, scene)
    check_joint_names(loaded, program, scene)
    job = StageJob(scene, RunFolder(program.parent.parent), progress)
    return replay(executor, job, plan, demo, out)


def replay_trajectories(
    executor: Any, files: list[Path], out: Path, manager: PluginManager, progress: Progress
) -> Figures:
    """Replay trajectory CSVs (RUN/<demo>/trajectory_<robot>.csv, one per robot, all of one
    demonstration folder), graded against that demonstration; write the result to `out`.
    Each robot follows its CSV's joints and gripper openings in time (workbench.exports.replay);
    the files are checked against the scene first: nothing is simulated or written for a
    file that does not fit."""
    from workbench.exports.replay import trajectory_plan

    folders = {Path(file).resolve().parent for file in files}
    if len(folders) > 1:
        raise DataFileError(
            f"{files[1]}: expected the trajectory CSVs of one demonstration folder, found "
            f"files in {len(folders)} folders"
        )
    run = RunFolder(Path(files[0]).resolve().parent.parent)
    demo = Path(files[0]).resolve().parent.name
    scene = load_scene(run.scene_root(), open_video=manager.open_video)
    if demo not in scene.demonstrations:
        raise DataFileError(
            f"{files[0]}: expected a file in a demonstration's folder of a run of {scene.root} "
            f"({', '.join(scene.demonstrations)}), found the folder '{demo}'"
        )
    plan = trajectory_plan(scene, demo, files)
    return replay(executor, StageJob(scene, run, progress), plan, demo, out)


class Pipeline:
    """Runs stages chosen by name; unknown names, unknown parameters and values of the wrong
    type fail when it is made, before anything is written. `notify` is told, in one line, of
    the stale outputs a stage's re-run removed."""

    def __init__(
        self,
        manager: PluginManager,
        choices: Mapping[str, StageChoice] | None = None,
        progress: Progress = no_progress,
        notify: Callable[[str], None] = lambda message: None,
    ) -> None:
        self.manager = manager
        self.choices = dict(choices or {})
        self.progress = progress
        self.notify = notify
        for stage, choice in self.choices.items():
            if choice.name is not None:
                manager.check_name(stage, choice.name)
        for stage in self.choices:
            self._resolved(stage)  # every given parameter checked before anything is written

    def _resolved(self, stage: str) -> tuple[StageImplementation, dict[str, Any]]:
        choice = self.choices.get(stage, StageChoice())
        implementation = self.manager.get(stage, choice.name)
        offered = ENTRIES[stage].extra_inputs
        unknown = [name for name in implementation.inputs if name not in offered]
        if unknown:
            raise PluginError(
                f"{stage} '{implementation.name}' asks for the inputs {unknown}, which the "
                f"{stage} stage does not offer; it offers: {', '.join(offered) or 'none'}"
            )
        try:
            return implementation, implementation.resolve_parameters(choice.parameters)
        except ValueError as error:
            raise PluginError(f"{stage} '{implementation.name}': {error}") from None

    def implementation_object(self, stage: str) -> Any:
        """The chosen implementation of a stage, built with its parameters."""
        implementation, parameters = self._resolved(stage)
        return implementation.factory(**parameters)

    def content_hash(self, scene_root: Path) -> str:
        """The content hash (content.py) of a run of the scene folder with these choices."""
        providers = {
            (stage, name): f"{plugin.distribution} {plugin.version}"
            for plugin in self.manager.describe()
            for stage, names in plugin.provides.items()
            for name in names
        }
        stages = {}
        for stage in STAGES:
            implementation, parameters = self._resolved(stage)
            name = implementation.name
            plugin = providers.get((stage, name))
            stages[stage] = {"name": name, "parameters": parameters, "plugin": plugin}
        return content_hash(scene_root, stages)

    def run_stage(self, stage: str, scene: Scene, run: RunFolder) -> Figures:
        """Run one stage on the run folder's saved inputs and record it in run.json, after
        removing the outputs its new ones make stale."""
        implementation, parameters = self._resolved(stage)
        self._remove_stale(stage, run)
        started = time.perf_counter()
        job = StageJob(scene, run, self.progress, implementation.inputs)
        try:
            worker = implementation.factory(**parameters)
            figures = getattr(work, ENTRIES[stage].work)(worker, job)
        except StageError:
            raise
        except WorkbenchError as error:
            demo = getattr(error, "demo", None)
            raise StageError(stage, implementation.name, str(error), demo) from error
        except Exception as error:
            error.add_note(f"raised in the {stage} stage by '{implementation.name}'")
            raise
        run.record_stage(
            stage, implementation.name, parameters, time.perf_counter() - started, figures
        )
        return figures

    def _remove_stale(self, stage: str, run: RunFolder) -> None:
        stale = downstream(stage)
        removed = run.remove_outputs({name: ENTRIES[name].writes for name in stale})
        if removed:
            listing = ", ".join(str(path.relative_to(run.root)) for path in removed)
            self.notify(
                f"{stage} re-run: removed the outputs it makes stale ({listing}); run "
                f"{', '.join(stale) or 'the report'} again to remake them"
            )

    def run_one(self, stage: str, scene: Scene, target: Path) -> Figures:
        """Run one stage into the run folder `target`, as a transaction. A stage starting
        from the scene begins a new run unless `target` is a run of the same scene."""
        same_scene = RunFolder(target).read_record().get("scene") == str(scene.root)
        continues = same_scene or not ENTRIES[stage].from_scene
        with run_transaction(Path(target), start_from_target=continues) as transaction:
            run = RunFolder(transaction.staging)
            if not continues:
                run.start(scene.root)
            figures = self.run_stage(stage, scene, run)
            transaction.commit()
        return figures

    def run(
        self, scene: Scene, target: Path, finish: Callable[[Path], None] | None = None
    ) -> Figures:
        """Run every stage in order on `scene` into the run folder `target`, as a transaction;
        returns and saves the headline figures, and records the run's content hash in run.json.
        `finish` is called with the committed folder while its lock is still held (the command
        line writes the report)."""
        with run_transaction(Path(target)) as transaction:
            run = RunFolder(transaction.staging)
            run.start(scene.root)
            summary = {"scene": scene.name}
            for entry in STAGE_TABLE:
                summary[entry.name] = self.run_stage(entry.name, scene, run)
            run.record_content_hash(self.content_hash(scene.root))
            write_json(run.summary_path, summary)
            transaction.commit()
            if finish is not None:
                finish(Path(target))
        return summary
