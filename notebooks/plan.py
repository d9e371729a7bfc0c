"""Plan: the robot operations the planner made of a saved run's segmented demonstration.

marimo edit notebooks/plan.py -- --run RUN_DIR
python notebooks/plan.py --run RUN_DIR     (no --run: makes a run of push_pick_push)
"""

import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium")

with app.setup:
    import marimo as mo

    from workbench.report.notebook import open_run, run_field, show
    from workbench.report.plan import plan_pictures, plan_rows


@app.cell
def _():
    mo.md("""
    # Plan

    Each robot's operations over time (blue push, orange pick and place, grey transit, green
    regrasp, purple hand-over), and the tool path of every operation in the reference frame
    (each robot's poses mapped by its calibrated frame) over the demonstrated object path.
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
        ["tracker", "calibrator", "reconstructor", "segmenter", "planner"],
        "plan",
    )
    mo.stop(not view.plans, mo.md(f"**{view.root} has no plan.json** yet."))
    _entry = view.record["stages"].get("planner", {})
    mo.md(f"Run `{view.root}`, planner `{_entry.get('name', '?')}`")
    return (view,)


@app.cell
def _(view):
    demo = mo.ui.dropdown(list(view.plans), value=next(iter(view.plans)), label="demonstration")
    mo.output.replace(demo)
    return (demo,)


@app.cell
def _(demo, view):
    show(mo, plan_pictures(view, demo.value))
    return


@app.cell
def _(demo, view):
    _plan = view.plans[demo.value]
    mo.vstack(
        [
            mo.md(
                f"## Operations\n\nRobots {', '.join(_plan.robots)}; poses in each robot's own "
                f"frame, the reference robot is `{_plan.reference_robot}`."
            ),
            mo.ui.table(plan_rows(_plan), selection=None),
        ]
    )
    return


if __name__ == "__main__":
    app.run()
