"""Calibration: a saved run's cameras (DLT) and robot frames, against the robots' grids.

marimo edit notebooks/calibrate.py -- --run RUN_DIR
python notebooks/calibrate.py --run RUN_DIR     (no --run: makes a run of push_pick_push)
"""

import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium")

with app.setup:
    import marimo as mo

    from workbench.report.calibration import (
        NO_GRIDS,
        calibration_grids,
        calibration_pictures,
        calibration_rows,
    )
    from workbench.report.notebook import notes, open_run, run_field, show


@app.cell
def _():
    mo.md("""
    # Calibration

    Each robot's hand-marker grid: where the calibrator saw the marker (**o**) and where the
    saved DLT coefficients put the robot's reported position (**+**); the residual of every
    grid point, and every robot's base frame in the reference robot's frame.
    """)
    return


@app.cell
def _():
    run_text = run_field(mo, "push_pick_push")
    mo.output.replace(run_text)
    return (run_text,)


@app.cell
def _(run_text):
    view = open_run(mo, run_text.value, "push_pick_push", ["calibrator"], "calibrate")
    mo.stop(view.calibration is None, mo.md(f"**{view.root} has no calibration.json** yet."))
    grids = calibration_grids(view.calibration)
    mo.md(f"Run `{view.root}`, reference robot `{view.calibration.reference_robot}`")
    return grids, view


@app.cell
def _(grids, view):
    _missing = [] if grids else [f"No grid figures: {NO_GRIDS}."]
    mo.vstack([notes(mo, _missing), show(mo, calibration_pictures(view, grids))])
    return


@app.cell
def _(view):
    _warnings = "\n".join(f"- {text}" for text in view.calibration.quality.warnings) or "none"
    mo.vstack(
        [
            mo.md("## Calibration quality"),
            mo.ui.table(calibration_rows(view.calibration), selection=None),
            mo.md(f"**Warnings and notes:**\n\n{_warnings}"),
        ]
    )
    return


if __name__ == "__main__":
    app.run()
