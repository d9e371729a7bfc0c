"""Replay: the plan of a saved run replayed in simulation, graded against the demonstration.

marimo edit notebooks/replay.py -- --run RUN_DIR
python notebooks/replay.py --run RUN_DIR     (no --run: makes a run of push_pick_push)
"""

import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium")

with app.setup:
    import marimo as mo

    from workbench.grading.metrics import replay_metric_rows
    from workbench.report.notebook import open_run, run_field, show
    from workbench.report.replay import replay_pictures, replay_rows


@app.cell
def _():
    mo.md("""
    # Replay

    The carton's path in the simulated replay (black) over the demonstrated one, the moving
    segments labelled with how far the replay strayed from them, the cell as rendered during
    the replay (when the run has the snapshots), and the replay graded against the tolerances.
    """)
    return


@app.cell
def _():
    run_text = run_field(mo, "push_pick_push")
    mo.output.replace(run_text)
    return (run_text,)


@app.cell
def _(run_text):
    view = open_run(
        mo,
        run_text.value,
        "push_pick_push",
        ["tracker", "calibrator", "reconstructor", "segmenter", "planner", "executor"],
        "replay",
    )
    _problems = "".join(f"\n- `{path}`: {text}" for path, text in view.problems.items())
    mo.stop(not view.replays, mo.md(f"**{view.root} has no readable replay.json**.{_problems}"))
    _entry = view.record["stages"].get("executor", {})
    mo.md(f"Run `{view.root}`, executor `{_entry.get('name', '?')}`{_problems}")
    return (view,)


@app.cell
def _(view):
    demo = mo.ui.dropdown(list(view.replays), value=next(iter(view.replays)), label="demonstration")
    mo.output.replace(demo)
    return (demo,)


@app.cell
def _(demo, view):
    show(mo, replay_pictures(view, demo.value))
    return


@app.cell
def _(demo, view):
    _replay = view.replays[demo.value]
    mo.vstack(
        [
            mo.md("## Graded against the tolerances"),
            mo.ui.table(replay_metric_rows(demo.value, _replay), selection=None),
            mo.md("## Replay figures"),
            mo.ui.table(replay_rows(_replay), selection=None),
        ]
    )
    return


if __name__ == "__main__":
    app.run()
