"""Hand: the demonstrator's hand as a gripper, its trajectory bundle and its grasps.

marimo edit notebooks/hand.py -- --run RUN_DIR
python notebooks/hand.py --run RUN_DIR     (no --run: makes a run of sample_data/bundle)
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


@app.cell
def _():
    mo.md("""
    # Hand

    The hand trajectory bundle of the `hand-energy` selector: for the tool point and each hand
    marker (wrist, thumb, index), every demonstration aligned by progress along its path, the
    selected member drawn thick. Then, per demonstration, the gripper opening the hand gives,
    the approach, transport and retreat shaded, the grasp (dashed) and the release (dotted)
    marked, and the true opening when the scene has `truth/`.
    """)
    return


@app.cell
def _():
    run_text = figures.run_field(mo, "bundle")
    mo.output.replace(run_text)
    return (run_text,)


@app.cell
def _(run_text):
    view = figures.open_run(
        mo,
        run_text.value,
        "bundle",
        ["tracker", "calibrator", "reconstructor", "segmenter", "bundle_selector"],
        "hand",
        {"bundle_selector": figures.StageChoice("hand-energy")},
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
            figures.show(mo, figures.hand_bundle_pictures(view.bundle)),
            mo.md("## Members"),
            mo.ui.table(figures.bundle_rows(view.bundle), selection=None),
        ]
    )
    return


@app.cell
def _(view):
    mo.stop(
        view.scene is None or not figures.hand_demos(view),
        mo.md(f"**{view.root} has no reconstructed hand markers with segments** yet."),
    )
    with mo.status.spinner(title="Grasp and release from the hand's opening"):
        _pictures = [
            picture
            for demo in figures.hand_demos(view)
            for picture in figures.opening_pictures(view, demo)
        ]
    mo.vstack([mo.md("## Gripper opening"), figures.show(mo, _pictures)])
    return


if __name__ == "__main__":
    app.run()
