"""The workbench: the pipeline stage by stage on a scene, each stage's plugin and parameters
chosen here, each result drawn.

    marimo edit notebooks/pipeline.py
    marimo run notebooks/pipeline.py -- --scene sample_data/bundle --out runs/mine
    python notebooks/pipeline.py [--scene SCENE_DIR] [--out DIR] [--stages tracker,calibrator]

Every stage runs through `workbench.framework.pipeline.Pipeline.run_stage` into its own run folder
under DIR/.stages (DIR defaults to runs/notebook-<scene>), named by a key of its plugin, its
parameters and its inputs: a change re-runs only the stages that depend on it, and a setting
tried before is not run again. The complete run is copied to DIR/latest.
"""

import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium", app_title="Teach-by-showing workbench")

with app.setup:
    import shutil
    import sys
    from pathlib import Path

    import marimo as mo

    sys.path.insert(0, str(Path(__file__).resolve().parent))  # notebooks/figures.py
    import figures

    from workbench.errors import PlanningError
    from workbench.framework.pipeline import StageChoice
    from workbench.framework.plugins import PluginManager
    from workbench.framework.table import DEFAULT_NAMES, STAGES
    from workbench.scene import load_scene

    def stage_picker(manager, stage):
        """A dropdown of every installed implementation of `stage` (entry points)."""
        names = list(manager.implementations(stage))
        default = DEFAULT_NAMES[stage] if DEFAULT_NAMES[stage] in names else names[0]
        return mo.ui.dropdown(names, value=default, label=f"{stage} plugin")

    def parameter_controls(implementation):
        """A UI element per parameter: checkbox (bool), slider (number), text (str)."""
        controls = {}
        for parameter in implementation.parameters:
            default, unit = parameter.default, f" ({parameter.unit})" if parameter.unit else ""
            label = f"{parameter.description}{unit}"  # the dictionary shows the name beside it
            if isinstance(default, bool):
                controls[parameter.name] = mo.ui.checkbox(value=default, label=label)
            elif isinstance(default, int):
                controls[parameter.name] = mo.ui.slider(
                    0, max(2 * default, 10), step=1, value=default, label=label,
                    show_value=True, include_input=True,
                )  # fmt: skip
            elif isinstance(default, float) and default > 0:
                controls[parameter.name] = mo.ui.slider(
                    0.0, 3 * default, step=default / 20, value=default, label=label,
                    show_value=True, include_input=True,
                )  # fmt: skip
            elif isinstance(default, float):
                controls[parameter.name] = mo.ui.number(value=default, step=0.1, label=label)
            else:
                controls[parameter.name] = mo.ui.text(value=str(default), label=label)
        return mo.ui.dictionary(controls)

    def stage_choice(picker, controls, manager, stage):
        """The StageChoice of a picker and its controls, values of the parameters' types."""
        implementation = manager.get(stage, picker.value)
        kinds = {parameter.name: type(parameter.default) for parameter in implementation.parameters}
        values = {name: kinds[name](value) for name, value in controls.value.items()}
        return StageChoice(picker.value, values)

    class StageRunner:
        """Runs a scene's stages into the notebook's cache as the dropdowns and controls
        choose: a stage already run with the same plugin, parameters and inputs is found, not
        run again (`figures.run_stage_cached`)."""

        def __init__(self, manager, scene, cache_dir, wanted_stages):
            self.manager, self.scene = manager, scene
            self.cache_dir, self.wanted_stages = cache_dir, wanted_stages

        def wants(self, stage):
            """False when --stages leaves `stage` out."""
            return stage in self.wanted_stages

        def run(self, stage, picker, controls, upstream):
            """`stage` run on the run folders `upstream`, showing progress: its run folder.
            Stops the cell when --stages leaves the stage out."""
            mo.stop(not self.wants(stage), mo.md(f"_{stage} not run (--stages)_"))
            choice = stage_choice(picker, controls, self.manager, stage)
            with mo.status.spinner(title=f"{stage}: {choice.name}") as spinner:
                progress = figures.throttled_progress(lambda text: spinner.update(subtitle=text))
                return figures.run_stage_cached(
                    self.manager, self.scene, stage, choice, upstream, self.cache_dir, progress
                )

    def stage_controls(heading, stage, picker, manager):
        """The parameter controls of the plugin `picker` chose for `stage`; the cell shows
        them under the stage's heading, the dropdown and the plugin's description."""
        implementation = manager.get(stage, picker.value)
        controls = parameter_controls(implementation)
        panel = mo.vstack(
            [
                mo.md(heading),
                picker,
                mo.md(f"_{implementation.description}_"),
                mo.accordion({f"parameters ({len(implementation.parameters)})": controls})
                if implementation.parameters
                else mo.md("_no parameters_"),
            ]
        )
        mo.output.replace(panel)
        return controls

    def demo_results(view, pictures, tables):
        """Per demonstration in `tables`: a heading, `pictures(view, demo)`, and a table of
        each list of rows in `tables[demo]`."""
        parts = []
        for demo, found in tables.items():
            parts += [mo.md(f"### {demo}"), figures.show(mo, pictures(view, demo))]
            parts += [mo.ui.table(rows, selection=None) for rows in found]
        return mo.vstack(parts)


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
    _scenes = figures.sample_scenes()
    _given = figures.cli_path(_args.get("scene"))
    scene_pick = mo.ui.dropdown(
        list(_scenes), value="push_pick_push" if "push_pick_push" in _scenes else None,
        label="sample scene",
    )  # fmt: skip
    scene_text = mo.ui.text(
        value=str(_given or ""), placeholder="or another scene folder", full_width=True
    )
    _stages = str(_args.get("stages") or ",".join(STAGES))
    wanted_stages = [stage.strip() for stage in _stages.split(",") if stage.strip()]
    out_arg = figures.cli_path(_args.get("out"))
    mo.output.replace(mo.hstack([scene_pick, scene_text], widths=[1, 2]))
    return out_arg, scene_pick, scene_text, wanted_stages


@app.cell
def _(out_arg, scene_pick, scene_text, wanted_stages):
    _folder = (
        Path(scene_text.value.strip()).expanduser()
        if scene_text.value.strip()
        else figures.sample_scenes()[scene_pick.value]
    )
    with mo.status.spinner(title=f"Reading the scene {_folder}"):
        scene = load_scene(_folder)
        manager = PluginManager.discover()
    base_dir = out_arg or figures.REPO / "runs" / f"notebook-{scene.name}"
    runner = StageRunner(manager, scene, base_dir / ".stages", wanted_stages)
    _problems = "\n".join(f"- {problem}" for problem in manager.problems)
    mo.output.replace(
        mo.md(
            f"**Scene** `{scene.name}`: cameras {', '.join(scene.camera_names)}, robots "
            f"{', '.join(scene.robots)}, demonstrations {', '.join(scene.demonstrations)}. "
            f"Runs in `{base_dir}`."
            + (f"\n\n**Plugin problems:**\n{_problems}" if _problems else "")
        )
    )
    return base_dir, manager, runner


@app.cell
def _(manager):
    tracker_pick = stage_picker(manager, "tracker")
    calibrator_pick = stage_picker(manager, "calibrator")
    reconstructor_pick = stage_picker(manager, "reconstructor")
    segmenter_pick = stage_picker(manager, "segmenter")
    bundle_pick = stage_picker(manager, "bundle_selector")
    planner_pick = stage_picker(manager, "planner")
    executor_pick = stage_picker(manager, "executor")
    return (
        bundle_pick,
        calibrator_pick,
        executor_pick,
        planner_pick,
        reconstructor_pick,
        segmenter_pick,
        tracker_pick,
    )


@app.cell
def _(manager, tracker_pick):
    tracker_controls = stage_controls("## 1. Tracking", "tracker", tracker_pick, manager)
    return (tracker_controls,)


@app.cell
def _(runner, tracker_controls, tracker_pick):
    tracker_dir = runner.run("tracker", tracker_pick, tracker_controls, [])
    tracked = figures.load_run(tracker_dir)
    return tracked, tracker_dir


@app.cell
def _(tracked):
    track_demo = mo.ui.dropdown(list(tracked.tracks), value=tracked.demos[0], label="demo")
    return (track_demo,)


@app.cell
def _(track_demo, tracked):
    _frames = tracked.tracks[track_demo.value].frame_count
    track_frame = mo.ui.slider(
        0, _frames - 1, value=_frames // 3, label="frame", show_value=True, full_width=True
    )
    mo.output.replace(mo.hstack([track_demo, track_frame], widths=[1, 3]))
    return (track_frame,)


@app.cell
def _(track_demo, track_frame, tracked):
    _tracks = tracked.tracks[track_demo.value]
    mo.output.replace(
        mo.vstack(
            [
                figures.show(
                    mo, figures.tracking_pictures(tracked, track_demo.value, track_frame.value)
                ),
                mo.md(f"Visible fraction: **{_tracks.visible.mean():.3f}**"),
            ]
        )
    )
    return


@app.cell
def _(calibrator_pick, manager):
    calibrator_controls = stage_controls(
        "## 2. Calibration", "calibrator", calibrator_pick, manager
    )
    return (calibrator_controls,)


@app.cell
def _(calibrator_controls, calibrator_pick, runner):
    calibrator_dir = runner.run("calibrator", calibrator_pick, calibrator_controls, [])
    calibrated = figures.load_run(calibrator_dir)
    return calibrated, calibrator_dir


@app.cell
def _(calibrated, manager):
    with mo.status.spinner(title="Calibration figures (finding the grid markers again)"):
        _pictures = figures.calibration_pictures(
            calibrated, figures.calibration_grids(calibrated, manager)
        )
    mo.output.replace(
        mo.vstack(
            [
                figures.show(mo, _pictures),
                mo.ui.table(figures.calibration_rows(calibrated.calibration), selection=None),
            ]
        )
    )
    return


@app.cell
def _(manager, reconstructor_pick):
    reconstructor_controls = stage_controls(
        "## 3. Reconstruction", "reconstructor", reconstructor_pick, manager
    )
    return (reconstructor_controls,)


@app.cell
def _(calibrator_dir, reconstructor_controls, reconstructor_pick, runner, tracker_dir):
    reconstructor_dir = runner.run(
        "reconstructor", reconstructor_pick, reconstructor_controls, [tracker_dir, calibrator_dir]
    )
    reconstructed = figures.load_run(reconstructor_dir)
    _rows = [
        {"demo": demo, "valid_pose_fraction": round(float(poses.valid.mean()), 4)}
        for demo, poses in reconstructed.poses.items()
    ]
    mo.output.replace(mo.ui.table(_rows, selection=None))
    return (reconstructor_dir,)


@app.cell
def _(manager, segmenter_pick):
    segmenter_controls = stage_controls("## 4. Segmentation", "segmenter", segmenter_pick, manager)
    return (segmenter_controls,)


@app.cell
def _(reconstructor_dir, runner, segmenter_controls, segmenter_pick):
    segmenter_dir = runner.run("segmenter", segmenter_pick, segmenter_controls, [reconstructor_dir])
    segmented = figures.load_run(segmenter_dir)
    _parts = []
    for _demo in segmented.demos:
        _parts += [
            mo.md(f"### {_demo}"),
            figures.show(mo, figures.segment_pictures(segmented, _demo)),
            mo.ui.table(
                figures.segment_rows(_demo, segmented.segmentations[_demo], segmented.poses[_demo]),
                selection=None,
            ),
        ]
    mo.output.replace(mo.vstack(_parts))
    return (segmenter_dir,)


@app.cell
def _(bundle_pick, manager):
    bundle_controls = stage_controls(
        "## 5. Trajectory bundle", "bundle_selector", bundle_pick, manager
    )
    return (bundle_controls,)


@app.cell
def _(bundle_controls, bundle_pick, reconstructor_dir, runner):
    bundle_dir = runner.run("bundle_selector", bundle_pick, bundle_controls, [reconstructor_dir])
    _bundle = figures.load_run(bundle_dir).bundle
    mo.output.replace(
        mo.vstack(
            [
                figures.show(mo, figures.bundle_pictures(_bundle)),
                mo.ui.table(figures.bundle_rows(_bundle), selection=None),
            ]
        )
    )
    return (bundle_dir,)


@app.cell
def _(manager, planner_pick):
    planner_controls = stage_controls("## 6. Planning", "planner", planner_pick, manager)
    return (planner_controls,)


@app.cell
def _(planner_controls, planner_pick, runner, segmenter_dir):
    planner_dir, _shown = None, mo.md("_planner not run (--stages)_")
    if runner.wants("planner"):
        try:
            planner_dir = runner.run("planner", planner_pick, planner_controls, [segmenter_dir])
        except PlanningError as error:
            _shown = mo.md(f"**No plan:**\n\n```\n{error}\n```")
    if planner_dir is not None:
        _planned = figures.load_run(planner_dir)
        _tables = {demo: [figures.plan_rows(plan)] for demo, plan in _planned.plans.items()}
        _shown = demo_results(_planned, figures.plan_pictures, _tables)
    mo.output.replace(_shown)
    return (planner_dir,)


@app.cell
def _(executor_pick, manager):
    executor_controls = stage_controls("## 7. Replay", "executor", executor_pick, manager)
    return (executor_controls,)


@app.cell
def _(executor_controls, executor_pick, planner_dir, runner):
    executor_dir, _shown = None, mo.md("_executor not run: no plan_")
    if not runner.wants("executor"):
        _shown = mo.md("_executor not run (--stages)_")
    elif planner_dir is not None:
        executor_dir = runner.run("executor", executor_pick, executor_controls, [planner_dir])
        _replayed = figures.load_run(executor_dir)
        _tables = {
            demo: [figures.replay_metric_rows(demo, replay), figures.replay_rows(replay)]
            for demo, replay in _replayed.replays.items()
        }
        _shown = demo_results(_replayed, figures.replay_pictures, _tables)
    mo.output.replace(_shown)
    return (executor_dir,)


@app.cell
def _(base_dir, bundle_dir, executor_dir, planner_dir, segmenter_dir):
    latest = base_dir / "latest"
    shutil.rmtree(latest, ignore_errors=True)
    _planned = [folder for folder in (planner_dir, executor_dir) if folder is not None]
    figures.merge_runs([segmenter_dir, bundle_dir, *_planned], latest)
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
