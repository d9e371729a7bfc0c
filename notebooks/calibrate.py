"""Calibration: a saved run's cameras (DLT) and robot frames, against the robots' grids.

marimo edit notebooks/calibrate.py -- --run RUN_DIR
python notebooks/calibrate.py --run RUN_DIR     (no --run: makes a run of push_pick_push)
"""

import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium")

with app.setup:
    import sys
    from pathlib import Path

    import marimo as mo

    sys.path.insert(0, str(Path(__file__).resolve().parent))  # notebooks/figures.py
    import figures

    def show(pictures):
        """Figures side by side, wrapping; alt texts name them in the exported HTML."""
        return mo.hstack([mo.image(data, alt=alt) for data, alt in pictures], wrap=True)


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
    run_text = mo.ui.text(
        value=str(figures.cli_path(mo.cli_args().get("run")) or ""),
        placeholder="empty: a run of sample_data/push_pick_push made by this notebook",
        label="run folder",
        full_width=True,
    )
    mo.output.replace(run_text)
    return (run_text,)


@app.cell
def _(run_text):
    with mo.status.spinner(title="Loading the run") as _spinner:
        _progress = figures.throttled_progress(lambda text: _spinner.update(subtitle=text))
        run_dir = figures.resolve_run(
            run_text.value,
            figures.SAMPLE_DATA / "push_pick_push",
            ["calibrator"],
            "calibrate",
            _progress,
        )
        view = figures.load_run(run_dir)
        mo.stop(view.calibration is None, mo.md(f"**{run_dir} has no calibration.json** yet."))
        _spinner.update(title="Finding the grid markers again (calibration videos)")
        grids = figures.calibration_grids(view)
    mo.md(f"Run `{view.root}`, reference robot `{view.calibration.reference_robot}`")
    return grids, view


@app.cell
def _(grids, view):
    _missing = "" if grids else "The calibrator of this run cannot show its grid observations."
    mo.vstack([mo.md(_missing), show(figures.calibration_pictures(view, grids))])
    return


@app.cell
def _(view):
    _warnings = "\n".join(f"- {text}" for text in view.calibration.warnings) or "none"
    mo.vstack(
        [
            mo.md("## Calibration quality"),
            mo.ui.table(figures.calibration_rows(view.calibration), selection=None),
            mo.md(f"**Warnings and notes:**\n\n{_warnings}"),
        ]
    )
    return


if __name__ == "__main__":
    app.run()
