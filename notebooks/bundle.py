"""Trajectory bundle: several demonstrations of one task and the member chosen.

marimo edit notebooks/bundle.py -- --run RUN_DIR
python notebooks/bundle.py --run RUN_DIR     (no --run: makes a run of sample_data/bundle)
"""

import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium")

with app.setup:
    import marimo as mo

    from workbench.report.bundle import bundle_pictures, bundle_rows
    from workbench.report.notebook import open_run, run_field, show


@app.cell
def _():
    mo.md("""
    # Trajectory bundle

    Every demonstration aligned by progress along its path; the selected member (least
    energy among those the robot can follow) is drawn thick, the mean dashed.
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
        ["tracker", "calibrator", "reconstructor", "bundle_selector"],
        "bundle",
    )
    mo.stop(view.bundle is None, mo.md(f"**{view.root} has no bundle.json** yet."))
    mo.md(
        f"Run `{view.root}`: {len(view.bundle.members)} members, selected `{view.bundle.selected}`"
    )
    return (view,)


@app.cell
def _(view):
    show(mo, bundle_pictures(view.bundle))
    return


@app.cell
def _(view):
    mo.vstack(
        [
            mo.md("## Members"),
            mo.ui.table(bundle_rows(view.bundle), selection=None),
        ]
    )
    return


if __name__ == "__main__":
    app.run()
