"""The workbench: the pipeline stage by stage on a scene, each stage's plugin and parameters
chosen here, each result drawn.

    marimo edit notebooks/pipeline.py
    marimo run notebooks/pipeline.py -- --scene sample_data/bundle --out runs/mine
    python notebooks/pipeline.py [--scene SCENE_DIR] [--out DIR] [--stages tracker,calibrator]
        [--tracker NAME --bundle-selector NAME ...]   (the plugins picked at the start)

Every stage runs through `workbench.framework.pipeline.Pipeline.run_stage` into its own run folder
under DIR/.stages (DIR defaults to runs/notebook-<scene>), named by a key of its plugin, its
parameters and its inputs: a change re-runs only the stages that depend on it, and a setting
tried before is not run again. The complete run is copied to DIR/latest.

A stage that stops with a clear error (a WorkbenchError: no marker found, a plan that cannot
be made, a plugin's malformed output) shows it in its own section, in red; the stages that
need its output say so. Any other exception is a bug: marimo shows its traceback.
"""

import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium", app_title="Teach-by-showing workbench")

with app.setup:
    import shutil
    from html import escape
    from pathlib import Path

    import marimo as mo

    from workbench.errors import WorkbenchError
    from workbench.framework.pipeline import StageChoice
    from workbench.framework.plugins import PluginManager
    from workbench.framework.table import DEFAULT_NAMES, STAGES
    from workbench.grading.metrics import replay_metric_rows
    from workbench.report.bundle import bundle_pictures, bundle_rows
    from workbench.report.calibration import (
        calibration_grids,
        calibration_pictures,
        calibration_rows,
    )
    from workbench.report.notebook import notebook_root, show
    from workbench.report.plan import plan_pictures, plan_rows
    from workbench.report.reconstruction import reconstruction_rows
    from workbench.report.replay import replay_pictures, replay_rows
    from workbench.report.runs import (
        cli_path,
        load_run,
        merge_runs,
        run_stage_cached,
        sample_scenes,
        throttled_progress,
    )
    from workbench.report.segmentation import segment_pictures, segment_rows
    from workbench.report.tracking import tracking_pictures
    from workbench.scene import load_scene

    # Until the stage table declares them: each stage's heading, and the stages whose run
    # folders it runs on.
    TITLES = {
        "tracker": "Tracking",
        "calibrator": "Calibration",
        "reconstructor": "Reconstruction",
        "segmenter": "Segmentation",
        "bundle_selector": "Trajectory bundle",
        "planner": "Planning",
        "executor": "Replay",
    }
    INPUTS = {
        "tracker": (),
        "calibrator": (),
        "reconstructor": ("tracker", "calibrator"),
        "segmenter": ("reconstructor",),
        "bundle_selector": ("reconstructor",),
        "planner": ("segmenter", "bundle_selector"),
        "executor": ("planner",),
    }

    def stage_picker(manager, stage, given=None):
        """A dropdown of every installed implementation of `stage` (entry points), showing
        `given` (from the command line) when installed, else the default."""
        names = list(manager.implementations(stage))
        default = DEFAULT_NAMES[stage] if DEFAULT_NAMES[stage] in names else names[0]
        value = given if given in names else default
        return mo.ui.dropdown(names, value=value, label=f"{stage} plugin")

    def failure(what, error):
        """A clear error (a WorkbenchError) in red: "`what`: the message"."""
        text = f"<p><strong>{escape(what)}:</strong> {escape(str(error))}</p>"
        return mo.callout(mo.Html(text), kind="danger")

    def slider_range(parameter, step, widest):
        """A slider's ends: from 0, or the parameter's declared lowest value (a step above an
        exclusive bound), to `widest` or its declared highest."""
        low = parameter.low if parameter.low is not None else 0
        if parameter.above is not None:
            low = max(low, parameter.above + step)
        high = widest if parameter.high is None else min(widest, parameter.high)
        return low, max(high, parameter.default)

    def parameter_controls(implementation):
        """A UI element per parameter: checkbox (bool), slider (number), text (str)."""
        controls = {}
        for parameter in implementation.parameters:
            default, unit = parameter.default, f" ({parameter.unit})" if parameter.unit else ""
            label = f"{parameter.description}{unit}"  # the dictionary shows the name beside it
            if isinstance(default, bool):
                controls[parameter.name] = mo.ui.checkbox(value=default, label=label)
            elif isinstance(default, int):
                low, high = slider_range(parameter, 1, max(2 * default, 10))
                controls[parameter.name] = mo.ui.slider(
                    low, high, step=1, value=default, label=label,
                    show_value=True, include_input=True,
                )  # fmt: skip
            elif isinstance(default, float) and default > 0:
                low, high = slider_range(parameter, default / 20, 3 * default)
                controls[parameter.name] = mo.ui.slider(
                    low, high, step=default / 20, value=default, label=label,
                    show_value=True, include_input=True,
                )  # fmt: skip
            elif isinstance(default, float):
                controls[parameter.name] = mo.ui.number(value=default, step=0.1, label=label)
            else:
                controls[parameter.name] = mo.ui.text(value=str(default), label=label)
        return mo.ui.dictionary(controls)

    def stage_choice(implementation, values):
        """The StageChoice of an implementation and its controls' values, converted to the
        parameters' types."""
        kinds = {parameter.name: type(parameter.default) for parameter in implementation.parameters}
        return StageChoice(implementation.name, {n: kinds[n](v) for n, v in values.items()})

    def stage_panel(stage, implementation, picker, controls):
        """A stage's heading, its plugin dropdown, the plugin's description and parameters."""
        number = STAGES.index(stage) + 1
        return mo.vstack(
            [
                mo.md(f"## {number}. {TITLES.get(stage, stage)}"),
                picker,
                mo.md(f"_{implementation.description}_"),
                mo.accordion({f"parameters ({len(implementation.parameters)})": controls})
                if implementation.parameters
                else mo.md("_no parameters_"),
            ]
        )

    def per_demo(view, demos, pictures, tables):
        """Per demonstration: a heading, `pictures(view, demo)`, a table of each list of rows
        `tables(demo)` gives."""
        parts = []
        for demo in demos:
            parts += [mo.md(f"### {demo}"), show(mo, pictures(view, demo))]
            parts += [mo.ui.table(rows, selection=None) for rows in tables(demo)]
        return mo.vstack(parts)

    def tracking_results(view, demo, frame):
        tracks = view.tracks[demo]
        return mo.vstack(
            [
                show(mo, tracking_pictures(view, demo, frame)),
                mo.md(f"Visible fraction: **{tracks.visible.mean():.3f}**"),
            ]
        )

    def stage_results(stage, view, demo, frame):
        """What a stage's run folder shows: its figures and tables."""
        shown = {
            "tracker": lambda: tracking_results(view, demo, frame),
            "calibrator": lambda: mo.vstack(
                [
                    show(mo, calibration_pictures(view, calibration_grids(view.calibration))),
                    mo.ui.table(calibration_rows(view.calibration), selection=None),
                ]
            ),
            "reconstructor": lambda: mo.ui.table(reconstruction_rows(view), selection=None),
            "segmenter": lambda: per_demo(
                view,
                view.segmentations,
                segment_pictures,
                lambda d: [segment_rows(d, view.segmentations[d], view.poses.get(d))],
            ),
            "bundle_selector": lambda: mo.vstack(
                [
                    show(mo, bundle_pictures(view.bundle)),
                    mo.ui.table(bundle_rows(view.bundle), selection=None),
                ]
            ),
            "planner": lambda: per_demo(
                view, view.plans, plan_pictures, lambda d: [plan_rows(view.plans[d])]
            ),
            "executor": lambda: per_demo(
                view,
                view.replays,
                replay_pictures,
                lambda d: [replay_metric_rows(d, view.replays[d]), replay_rows(view.replays[d])],
            ),
        }
        return shown[stage]() if stage in shown else mo.md(f"_{stage}: run in `{view.root}`_")


@app.cell
def _():
    mo.md("""
    # Teach-by-showing workbench

    Pick a scene, then for each stage a plugin (every implementation installed through the
    `workbench` entry points is listed) and its parameters. Each stage runs when its inputs
    change, and only then; its result is drawn below it.
    """)
    return


@app.cell
def _():
    _args = mo.cli_args()
    _scenes = sample_scenes(notebook_root(mo))
    _given = cli_path(_args.get("scene"))
    scene_pick = mo.ui.dropdown(
        list(_scenes), value="push_pick_push" if "push_pick_push" in _scenes else None,
        label="sample scene",
    )  # fmt: skip
    scene_text = mo.ui.text(
        value=str(_given or ""), placeholder="or another scene folder", full_width=True
    )
    _stages = str(_args.get("stages") or ",".join(STAGES))
    wanted_stages = [stage.strip() for stage in _stages.split(",") if stage.strip()]
    out_arg = cli_path(_args.get("out"))
    mo.output.replace(mo.hstack([scene_pick, scene_text], widths=[1, 2]))
    return out_arg, scene_pick, scene_text, wanted_stages


@app.cell
def _(out_arg, scene_pick, scene_text):
    _folder = (
        Path(scene_text.value.strip()).expanduser()
        if scene_text.value.strip()
        else sample_scenes(notebook_root(mo))[scene_pick.value]
    )
    try:
        with mo.status.spinner(title=f"Reading the scene {_folder}"):
            scene = load_scene(_folder)
            manager = PluginManager.discover()
    except WorkbenchError as error:
        mo.stop(True, failure("Scene not read", error))
    base_dir = out_arg or Path("runs") / f"notebook-{scene.name}"
    _problems = "\n".join(f"- {problem}" for problem in manager.problems)
    mo.output.replace(
        mo.md(
            f"**Scene** `{scene.name}`: cameras {', '.join(scene.camera_names)}, robots "
            f"{', '.join(scene.robots)}, demonstrations {', '.join(scene.demonstrations)}. "
            f"Runs in `{base_dir}`."
            + (f"\n\n**Plugin problems:**\n{_problems}" if _problems else "")
        )
    )
    return base_dir, manager, scene


@app.cell
def _(manager):
    _given = mo.cli_args()
    pickers = mo.ui.dictionary(
        {
            stage: stage_picker(manager, stage, _given.get(stage.replace("_", "-")))
            for stage in STAGES
        }
    )
    controls = mo.ui.dictionary(
        {
            stage: mo.ui.dictionary(
                {
                    name: parameter_controls(implementation)
                    for name, implementation in manager.implementations(stage).items()
                }
            )
            for stage in STAGES
        }
    )
    return controls, pickers


@app.cell
def _(scene):
    track_demo = mo.ui.dropdown(
        list(scene.demonstrations), value=next(iter(scene.demonstrations)), label="demo"
    )
    return (track_demo,)


@app.cell
def _(scene, track_demo):
    _frames = min(v.frame_count for v in scene.demonstrations[track_demo.value].videos.values())
    track_frame = mo.ui.slider(
        0, _frames - 1, value=_frames // 3, label="frame", show_value=True, full_width=True
    )
    return (track_frame,)


@app.cell
def _(
    base_dir,
    controls,
    manager,
    pickers,
    scene,
    track_demo,
    track_frame,
    wanted_stages,
):
    stage_dirs = {}
    for _stage in STAGES:
        _implementation = manager.get(_stage, pickers.value[_stage])
        _controls = controls[_stage][_implementation.name]
        _parts = [stage_panel(_stage, _implementation, pickers[_stage], _controls)]
        _missing = [name for name in INPUTS.get(_stage, ()) if name not in stage_dirs]
        if _stage not in wanted_stages:
            _parts.append(mo.md(f"_{_stage} not run (--stages)_"))
        elif _missing:
            _parts.append(mo.md(f"_{_stage} not run: no {', '.join(_missing)} run_"))
        else:
            _choice = stage_choice(_implementation, controls.value[_stage][_implementation.name])
            _upstream = [stage_dirs[name] for name in INPUTS.get(_stage, ())]
            try:
                with mo.status.spinner(title=f"{_stage}: {_choice.name}") as _spinner:
                    stage_dirs[_stage] = run_stage_cached(
                        manager, scene, _stage, _choice, _upstream, base_dir / ".stages",
                        throttled_progress(lambda text: _spinner.update(subtitle=text)),
                    )  # fmt: skip
            except WorkbenchError as error:
                _parts.append(failure(f"{TITLES.get(_stage, _stage)} failed", error))
            else:
                _view = load_run(stage_dirs[_stage])
                _extra = [mo.hstack([track_demo, track_frame], widths=[1, 3])]
                _parts += (_extra if _stage == "tracker" else []) + [
                    stage_results(_stage, _view, track_demo.value, track_frame.value)
                ]
        mo.output.append(mo.vstack(_parts))
    return (stage_dirs,)


@app.cell
def _(base_dir, stage_dirs):
    latest = base_dir / "latest"
    shutil.rmtree(latest, ignore_errors=True)
    merge_runs(list(stage_dirs.values()), latest)
    mo.output.replace(
        mo.md(
            f"""
            ## The run

            Every stage's files are in `{latest}`. Its report, viewable without network:
            `workbench report {latest}`
            """
        )
    )
    return


if __name__ == "__main__":
    app.run()
