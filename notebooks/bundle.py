"""Trajectory bundle: several demonstrations of one task and the member chosen.

marimo edit notebooks/bundle.py -- --run RUN_DIR
python notebooks/bundle.py --run RUN_DIR     (no --run: makes a run of sample_data/bundle)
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
    # Trajectory bundle

    Every demonstration aligned by progress along its path; the selected member (least
    energy among those the robot can follow) is drawn thick, the mean dashed.
    """)
    return


@app.cell
def _():
    run_text = mo.ui.text(
        value=str(figures.cli_path(mo.cli_args().get("run")) or ""),
        placeholder="empty: a run of sample_data/bundle (3 demonstrations) made here",
        label="run folder",
        full_width=True,
    )
    mo.output.replace(run_text)
    return (run_text,)


@app.cell
def _(run_text):
    with mo.status.spinner(title="Loading the run") as _spinner:
        run_dir = figures.resolve_run(
            run_text.value,
            figures.SAMPLE_DATA / "bundle",
            ["tracker", "calibrator", "reconstructor", "bundle_selector"],
            "bundle",
            figures.throttled_progress(lambda text: _spinner.update(subtitle=text)),
        )
        view = figures.load_run(run_dir)
    mo.stop(view.bundle is None, mo.md(f"**{run_dir} has no bundle.json** yet."))
    mo.md(
        f"Run `{view.root}`: {len(view.bundle.members)} members, selected `{view.bundle.selected}`"
    )
    return (view,)


@app.cell
def _(view):
    show(figures.bundle_pictures(view.bundle))
    return


@app.cell
def _(view):
    mo.vstack(
        [
            mo.md("## Members"),
            mo.ui.table(figures.bundle_rows(view.bundle), selection=None),
        ]
    )
    return


if __name__ == "__main__":
    app.run()
