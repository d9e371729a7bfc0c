"""Hand: the demonstrator's hand as a gripper, its trajectory bundle and its grasps.

marimo edit notebooks/hand.py -- --run RUN_DIR
python notebooks/hand.py --run RUN_DIR     (no --run: makes a run of sample_data/bundle)
"""

import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium")

with app.setup:
    import marimo as mo

    from workbench.framework.pipeline import StageChoice
    from workbench.report.bundle import bundle_rows, hand_bundle_pictures, opening_pictures
    from workbench.report.notebook import notes, open_run, run_field, show
    from workbench.report.runs import hand_demos


@app.cell
def _():
    mo.md("""
    # Hand

    The hand trajectory bundle of the `hand-energy` selector: for the tool point and each hand
    marker (wrist, thumb, index), every demonstration aligned by progress along its path, the
    selected member drawn thick. Then, per demonstration, the gripper opening the hand gives,
    with the carries the `hand-mimic` planner saved in plan.json: the approach, transport and
    retreat shaded, the grasp (dashed) and the release (dotted) marked; and the true opening
    when the scene has `truth/`.
    """)
    return


@app.cell
def _():
    run_text = run_field(mo, "bundle")
    mo.output.replace(run_text)
    return (run_text,)


@app.cell
def _(run_text):
    view = open_run(
        mo,
        run_text.value,
        "bundle",
        ["tracker", "calibrator", "reconstructor", "segmenter", "bundle_selector", "planner"],
        "hand",
        {"bundle_selector": StageChoice("hand-energy"), "planner": StageChoice("hand-mimic")},
    )
    _entry = view.record["stages"].get("bundle_selector", {})
    mo.md(f"Run `{view.root}`, bundle selector `{_entry.get('name', '?')}`")
    return (view,)


@app.cell
def _(view):
    mo.stop(
        view.bundle is None or not view.bundle.components,
        mo.md(f"**{view.root} has no hand bundle** (bundle.json with components)."),
    )
    mo.vstack(
        [
            mo.md(f"## Hand trajectory bundle: selected `{view.bundle.selected}`"),
            show(mo, hand_bundle_pictures(view.bundle)),
            mo.md("## Members"),
            mo.ui.table(bundle_rows(view.bundle), selection=None),
        ]
    )
    return


@app.cell
def _(view):
    mo.stop(
        view.scene is None or not hand_demos(view),
        mo.md(f"**{view.root} has no reconstructed hand markers with segments** yet."),
    )
    _pictures, _left_out = opening_pictures(view)
    mo.vstack([mo.md("## Gripper opening"), show(mo, _pictures), notes(mo, _left_out)])
    return


if __name__ == "__main__":
    app.run()
