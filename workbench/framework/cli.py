"""The `workbench` command: run the pipeline, one stage, the simulator, or list plugins.

A command imports the pipeline, the scene loader or the report when it runs, so that
`workbench report`, `plugins` and `--help` start without loading the stages' libraries.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import traceback
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import workbench
from workbench.errors import Terminated, WorkbenchError
from workbench.framework.plugins import PluginManager, PluginWarning
from workbench.framework.progress import TerminalProgress
from workbench.framework.runfolder import RunFolder
from workbench.framework.summary import summary_table
from workbench.framework.table import ENTRIES, STAGE_TABLE, STAGES, downstream
from workbench.framework.transaction import (
    check_parents,
    describe,
    recover,
    run_lock,
    writable_parent,
)

if TYPE_CHECKING:
    from workbench.framework.pipeline import StageChoice
    from workbench.scene import Scene

DEFAULT_SCENE = Path("sample_data") / "push_pick_push"
STAGE_COMMANDS = {entry.command: entry.name for entry in STAGE_TABLE}


def default_scene() -> Path:
    """The shipped sample scene: in the working folder, or beside the installed sources."""
    from workbench.scene.samples import sample_data_dir

    samples = sample_data_dir()
    if samples is not None and (samples / DEFAULT_SCENE.name / "scene.toml").is_file():
        return samples / DEFAULT_SCENE.name
    raise WorkbenchError(
        f"no SCENE given and no {DEFAULT_SCENE}/scene.toml found here; "
        "pass a scene folder, e.g. `workbench run path/to/scene`"
    )


def _add_stage_options(parser: argparse.ArgumentParser, stages: Sequence[str]) -> None:
    for stage in stages:
        parser.add_argument(
            f"--{stage.replace('_', '-')}",
            dest=stage,
            metavar="NAME",
            help=f"the {stage} implementation to use (see `workbench plugins`)",
        )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="STAGE.PARAM=VALUE",
        help="set a stage parameter, e.g. --set tracker.gate_sigma=4 (repeatable)",
    )
    parser.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help="a TOML file with a table per stage: name = ..., [STAGE.parameters]",
    )


def _add_workers_option(parser: argparse.ArgumentParser, meaning: str) -> None:
    parser.add_argument("--workers", type=int, metavar="N", help=meaning)


def _check_count(value: int | None, option: str, least: int) -> None:
    if value is not None and value < least:
        raise WorkbenchError(f"{option} expects a count of at least {least}, found {value}")


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="workbench",
        description="Teach robots by showing: demonstrations filmed by two cameras become "
        "robot programs, replayed in simulation.",
    )
    parser.add_argument("--version", action="version", version=f"workbench {workbench.__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = commands.add_parser(
        "run",
        help="run the whole pipeline on a scene folder",
        description="Run every stage on SCENE and write the run folder.",
    )
    run.add_argument("scene", nargs="?", type=Path, help=f"scene folder (default: {DEFAULT_SCENE})")
    run.add_argument("--out", type=Path, help="run folder to write (default: runs/<scene name>)")
    run.add_argument(
        "--no-report", action="store_true", help="write no report (`workbench report RUN` later)"
    )
    _add_stage_options(run, STAGES)

    batch = commands.add_parser(
        "batch",
        help="run the whole pipeline on many scenes at once, on Dask",
        description="Run every stage on each SCENE (a scene folder, or a folder holding "
        "scene folders) into RUNS/<scene name>, side by side on a local Dask cluster or on "
        "the cluster at --scheduler; then write RUNS/batch.json, batch.csv and index.html. "
        "A scene whose run folder is complete and current (same scene files, stage choices, "
        "parameters and versions) is skipped unless --force (docs/batch.md).",
    )
    batch.add_argument(
        "scenes", nargs="*", type=Path, metavar="SCENE", help="scene folders, or folders of them"
    )
    batch.add_argument(
        "--out", type=Path, default=Path("runs"), metavar="RUNS", help="batch folder (default runs)"
    )
    _add_workers_option(batch, "a local cluster of N worker processes (default: one per core)")
    batch.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="the scheduler of an existing Dask cluster, e.g. tcp://host:8786",
    )
    batch.add_argument(
        "--retries",
        type=int,
        default=2,
        metavar="K",
        help="run a scene again when its worker died, up to K times (default 2)",
    )
    batch.add_argument(
        "--force", action="store_true", help="run every scene, also those already current"
    )
    batch.add_argument("--no-report", action="store_true", help="write no report per scene")
    _add_stage_options(batch, STAGES)

    commands.add_parser(
        "plugins",
        help="list installed plugins and the stages they provide",
        description="List installed plugins, their versions and implementations.",
    )

    simulate = commands.add_parser(
        "simulate",
        help="render a synthetic scene folder from a recipe, or a random family of them",
        description="Render a scene folder from a recipe TOML file (RECIPE OUT), or, with "
        "--random N, N random demonstrations into OUT/random-<seed>/ with their recipes in "
        "OUT/recipes/ (scenes already rendered from the same recipe are kept).",
    )
    simulate.add_argument(
        "paths",
        nargs="+",
        type=Path,
        metavar="[RECIPE] OUT",
        help="a recipe file (e.g. sample_data/recipes/*.toml) and the scene folder to write "
        "(must not exist); with --random, only the folder of the family",
    )
    simulate.add_argument(
        "--random", type=int, metavar="N", help="render N seeded random demonstrations"
    )
    simulate.add_argument(
        "--seed", type=int, default=0, help="seed of the first random demonstration (default 0)"
    )
    simulate.add_argument(
        "--size", metavar="WxH", help="image size in pixels instead of the recipe's, e.g. 320x208"
    )
    _add_workers_option(
        simulate,
        "with --random, render on a local Dask cluster of N worker processes "
        "(default: one after another in this process)",
    )
    simulate.add_argument(
        "--no-shadows", action="store_true", help="render without shadows (about twice as fast)"
    )

    report = commands.add_parser(
        "report",
        help="write a run's report, viewable without network access",
        description="Export notebooks/report.py for RUN into RUN/report/index.html, with "
        "marimo's frontend files beside it; view it with "
        "`python -m http.server --directory RUN/report`.",
    )
    report.add_argument("run", type=Path, help="run folder")
    report.add_argument(
        "--compare",
        type=Path,
        metavar="OTHER_RUN",
        help="another run of the same scene (another planner, say): the report compares the "
        "two runs' replays per demonstration",
    )

    for entry in STAGE_TABLE:
        stage, writes = entry.name, ", ".join(entry.writes)
        if entry.from_scene:
            sub = commands.add_parser(
                entry.command,
                help=f"run the {stage} alone on a scene",
                description=f"Run the {stage} on SCENE, into the run folder (writes {writes}).",
            )
            sub.add_argument("scene", type=Path, help="scene folder")
            sub.add_argument("--out", type=Path, required=True, help="run folder to write")
        else:
            stale = ", ".join(downstream(stage)) or "none"
            sub = commands.add_parser(
                entry.command,
                help=f"run the {stage} alone on a saved run",
                description=f"Run the {stage} on the saved outputs of RUN (reads "
                f"{', '.join(entry.reads)}; writes {writes}). The outputs of the stages that "
                f"read them ({stale}), the summary and the report are removed.",
            )
            sub.add_argument("run", type=Path, help="run folder holding the earlier stages' output")
        if stage == "executor":
            sub.description += (
                " RUN may also be a program.json, replayed on its own, or a robot's trajectory"
                " CSV (RUN/<demo>/trajectory_<robot>.csv) with those of the other robots after"
                " it: each robot follows its joints and gripper openings in time, as a cell"
                " runs them."
            )
            sub.add_argument("more", type=Path, nargs="*", help="the other robots' trajectory CSVs")
            sub.add_argument(
                "--out-file",
                type=Path,
                help="replay result of a program.json or CSVs (default: beside it)",
            )
        _add_stage_options(sub, (stage,))
    return parser


def _stage_choices(arguments: argparse.Namespace, stages: Sequence[str]) -> dict[str, StageChoice]:
    from workbench.framework.pipeline import StageChoice, load_config

    choices = load_config(arguments.config) if arguments.config else {}
    for stage in stages:
        name = getattr(arguments, stage, None)
        if name:
            choices.setdefault(stage, StageChoice()).name = name
    for setting in arguments.set:
        key, equals, value = setting.partition("=")
        stage, dot, parameter = key.partition(".")
        if not (equals and dot and parameter) or stage not in stages:
            raise WorkbenchError(
                f"--set expects STAGE.PARAM=VALUE with STAGE one of "
                f"{', '.join(stages)}; found '{setting}'"
            )
        choices.setdefault(stage, StageChoice()).parameters[parameter] = value
    return choices


def _discover() -> PluginManager:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PluginWarning)
        manager = PluginManager.discover()
        manager.describe()
    for problem in manager.problems:
        print(f"warning: {problem}", file=sys.stderr)
    return manager


def _warn(message: str) -> None:
    print(f"workbench: {message}", file=sys.stderr)


def _load_scene(path: Path, manager: PluginManager) -> Scene:
    from workbench.scene import load_scene

    return load_scene(path, open_video=manager.open_video)


def _command_plugins() -> int:
    manager = _discover()
    if not manager.plugins:
        print("no plugins installed")
    for plugin in manager.plugins:
        print(f"{plugin.name} ({plugin.distribution} {plugin.version})")
        for stage, names in plugin.provides.items():
            for name in names:
                description = manager.implementations(stage)[name].description
                print(f"  {stage:<14} {name:<20} {description}")
    missing = [stage for stage in STAGES if not manager.implementations(stage)]
    if missing:
        print(f"stages with no implementation installed: {', '.join(missing)}")
    return 0


def _command_run(arguments: argparse.Namespace) -> int:
    from workbench.framework.pipeline import Pipeline
    from workbench.scene import run_folder_name

    manager = _discover()
    pipeline = Pipeline(manager, _stage_choices(arguments, STAGES), TerminalProgress(), _warn)
    scene = _load_scene(arguments.scene or default_scene(), manager)
    out = arguments.out or Path("runs") / run_folder_name(scene.name)

    def finish(run: Path) -> None:
        print(f"run of scene '{scene.name}' written to {run}")
        if not arguments.no_report:
            _write_report(run)

    summary = pipeline.run(scene, out, finish)
    print(summary_table(summary, RunFolder(out).read_record()))
    return 0


def _write_report(run: Path) -> None:
    """Write the run's report; a report that cannot be made is a warning, the run stands."""
    from workbench.report.export import write_report

    try:
        print(f"report written to {write_report(run)}")
    except WorkbenchError as error:
        print(f"warning: no report written: {error}", file=sys.stderr)


def _command_report(arguments: argparse.Namespace) -> int:
    from workbench.report.export import checked_run_folder, write_report

    checked_run_folder(arguments.run)
    with run_lock(arguments.run):  # no run replaces the folder while its report is made
        recover(arguments.run)
        page = write_report(arguments.run, arguments.compare)
    print(f"report written to {page}")
    print(f"view it: python -m http.server --directory {page.parent} 8000, open localhost:8000")
    return 0


def _command_replay_program(arguments: argparse.Namespace) -> int:
    """Replay a program.json on its own: the demonstration it grades against is the one in the
    run folder it was written to."""
    from workbench.framework.pipeline import Pipeline, replay_program

    manager = _discover()
    executor = Pipeline(manager, _stage_choices(arguments, ("executor",))).implementation_object(
        "executor"
    )
    out = arguments.out_file or arguments.run.with_name("replay_of_program.json")
    figures = replay_program(executor, arguments.run, out, manager, TerminalProgress())
    print(f"replay of {arguments.run} written to {out}: {figures}")
    return 0


def _command_replay_trajectories(arguments: argparse.Namespace) -> int:
    """Replay trajectory CSVs: the demonstration they grade against is the one of the run
    folder they were written to."""
    from workbench.framework.pipeline import Pipeline, replay_trajectories

    manager = _discover()
    executor = Pipeline(manager, _stage_choices(arguments, ("executor",))).implementation_object(
        "executor"
    )
    files = [arguments.run, *arguments.more]
    out = arguments.out_file or arguments.run.with_name("replay_of_trajectory.json")
    figures = replay_trajectories(executor, files, out, manager, TerminalProgress())
    print(f"replay of {', '.join(map(str, files))} written to {out}: {figures}")
    return 0


def _command_stage(arguments: argparse.Namespace, stage: str) -> int:
    from workbench.framework.pipeline import Pipeline

    if stage == "executor" and arguments.run.suffix == ".csv":
        return _command_replay_trajectories(arguments)
    if stage == "executor" and arguments.more:
        raise WorkbenchError(
            f"replay takes one run folder or program.json; further files are for trajectory "
            f"CSVs, found {arguments.more[0]} after {arguments.run}"
        )
    if stage == "executor" and arguments.run.suffix == ".json":
        return _command_replay_program(arguments)
    manager = _discover()
    pipeline = Pipeline(manager, _stage_choices(arguments, (stage,)), TerminalProgress(), _warn)
    if ENTRIES[stage].from_scene:
        scene, target = _load_scene(arguments.scene, manager), arguments.out
    else:
        target = arguments.run
        scene = _load_scene(RunFolder(target).scene_root(), manager)
    figures = pipeline.run_one(stage, scene, target)
    print(f"{stage} written to {target}: {figures}")
    return 0


def _command_batch(arguments: argparse.Namespace) -> int:
    from workbench.framework.batch import FAILED, BatchOptions, batch, outcome_line, scene_folders
    from workbench.framework.pipeline import Pipeline

    _check_count(arguments.workers, "--workers", 1)
    _check_count(arguments.retries, "--retries", 0)
    if arguments.workers is not None and arguments.scheduler is not None:
        raise WorkbenchError(
            "--workers sizes a local cluster, and the cluster at --scheduler has its own "
            "workers: give one of the two"
        )
    scenes = scene_folders(arguments.scenes)
    pipeline = Pipeline(_discover(), _stage_choices(arguments, STAGES))
    options = BatchOptions(
        arguments.workers,
        arguments.scheduler,
        arguments.retries,
        arguments.force,
        not arguments.no_report,
    )
    outcomes = batch(scenes, arguments.out, pipeline, options, say=_warn)
    print("\n".join(outcome_line(outcome) for outcome in outcomes))
    print(f"batch summary written to {arguments.out}/batch.json, batch.csv and index.html")
    failed = [outcome for outcome in outcomes if outcome.status == FAILED]
    for outcome in failed:
        _warn(f"scene '{outcome.name}' failed: {outcome.error}")
    if failed:
        names = ", ".join(outcome.name for outcome in failed)
        raise WorkbenchError(
            f"{len(failed)} of {len(outcomes)} scenes failed ({names}); the others are done, "
            f"each failure is listed in {arguments.out}/batch.csv and index.html"
        )
    return 0


def _render_overrides(arguments: argparse.Namespace) -> dict[str, object]:
    """Recipe overrides from --size and --no-shadows."""
    overrides: dict[str, object] = {"lighting.shadow": False} if arguments.no_shadows else {}
    if arguments.size:
        width, times, height = arguments.size.partition("x")
        if not (times and width.isdigit() and height.isdigit() and int(width) * int(height)):
            raise WorkbenchError(
                f"--size expects WIDTHxHEIGHT in pixels, e.g. 320x208; found '{arguments.size}'"
            )
        overrides |= {"video.width": int(width), "video.height": int(height)}
    return overrides


def _command_simulate(arguments: argparse.Namespace) -> int:
    from workbench.simulation import simulate_scene
    from workbench.simulation.families import render_family

    expected = 1 if arguments.random is not None else 2
    if len(arguments.paths) != expected:
        usage = "--random N OUT" if expected == 1 else "RECIPE OUT (or --random N OUT)"
        raise WorkbenchError(
            f"workbench simulate expects {usage}; found {len(arguments.paths)} paths"
        )
    out, overrides = arguments.paths[-1], _render_overrides(arguments)
    check_parents(out, "scene folder")
    writable_parent(out)
    if arguments.random is not None:
        _check_count(arguments.random, "--random", 1)
        _check_count(arguments.workers, "--workers", 1)
        family = (out, arguments.random, arguments.seed, TerminalProgress(), overrides)
        if arguments.workers is None:
            scenes = render_family(*family)
        else:
            from workbench.framework.engine import dask_client, map_all

            with dask_client(arguments.workers, announce=_warn) as client:
                bar = TerminalProgress()

                def rendered(label: str, done: int, total: int) -> None:
                    bar("random demonstrations", done, total)

                scenes = render_family(
                    *family, render=lambda *jobs: map_all(client, *jobs, progress=rendered)
                )
        print(f"{len(scenes)} random demonstrations written to {out}")
        return 0
    if arguments.workers is not None:
        raise WorkbenchError("--workers renders a random family (--random N) side by side")
    if out.exists():
        raise WorkbenchError(f"{out} already exists; choose a new scene folder")
    simulate_scene(arguments.paths[0], out, progress=TerminalProgress(), overrides=overrides)
    print(f"scene written to {out}")
    return 0


def _command(arguments: argparse.Namespace) -> int:
    if arguments.command == "plugins":
        return _command_plugins()
    if arguments.command == "batch":
        return _command_batch(arguments)
    if arguments.command == "run":
        return _command_run(arguments)
    if arguments.command == "simulate":
        return _command_simulate(arguments)
    if arguments.command == "report":
        return _command_report(arguments)
    return _command_stage(arguments, STAGE_COMMANDS[arguments.command])


def _notes(error: BaseException) -> None:
    for note in getattr(error, "__notes__", ()):
        print(f"workbench: {note}", file=sys.stderr)


def _report_bug(error: Exception) -> None:
    """Say that a bug stopped the command and where its traceback is kept, then print it."""
    attempt = getattr(error, "attempt", None)
    if attempt is not None:
        log = Path(attempt) / "error.log"
    else:
        log = Path(tempfile.gettempdir()) / f"workbench-error-{os.getpid()}.log"
        log.write_text(describe(error), encoding="utf-8")
    print(
        f"workbench: internal error: {type(error).__name__} is a bug in the workbench or a "
        f"plugin, not a problem with the input; please report it with its traceback, "
        f"which follows and is kept in {log}",
        file=sys.stderr,
    )
    traceback.print_exception(error)


def _terminate(signum: int, frame: object) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `workbench` console script; returns the exit status: 0 done, 1 a
    bug (its traceback printed), 2 bad input or a stage failure (one message), 130
    interrupted, 143 terminated."""
    arguments = _build_parser().parse_args(argv)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return _command(arguments)
    except WorkbenchError as error:
        print(f"workbench: error: {error}", file=sys.stderr)
        _notes(error)
        return 2
    except KeyboardInterrupt as error:
        terminated = isinstance(error, Terminated)
        print(f"workbench: {'terminated' if terminated else 'interrupted'}", file=sys.stderr)
        _notes(error)
        return 143 if terminated else 130
    except Exception as error:
        _report_bug(error)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
