"""Segmentation: a saved run's object path cut into rest, constrained and unconstrained motion.

marimo edit notebooks/segment.py -- --run RUN_DIR
python notebooks/segment.py --run RUN_DIR     (no --run: makes a run of push_pick_push)
"""

import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium")

with app.setup:
    import marimo as mo

    from workbench.report.notebook import open_run, run_field, show
    from workbench.report.segmentation import segment_pictures, segment_rows


@app.cell
def _():
    mo.md("""
    # Segmentation

    The object path coloured by segment kind (grey rest, blue constrained: pushed on the
    plane drawn under it, orange unconstrained: picked and placed), and its speed over time.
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
        ["tracker", "calibrator", "reconstructor", "segmenter"],
        "segment",
    )
    mo.stop(not view.segmentations, mo.md(f"**{view.root} has no segments.json** yet."))
    _entry = view.record["stages"].get("segmenter", {})
    mo.md(f"Run `{view.root}`, segmenter `{_entry.get('name', '?')}`")
    return (view,)


@app.cell
def _(view):
    demo = mo.ui.dropdown(
        list(view.segmentations), value=next(iter(view.segmentations)), label="demonstration"
    )
    mo.output.replace(demo)
    return (demo,)


@app.cell
def _(demo, view):
    mo.stop(demo.value not in view.poses, mo.md(f"No poses.csv for {demo.value}."))
    show(mo, segment_pictures(view, demo.value))
    return


@app.cell
def _(demo, view):
    _segmentation = view.segmentations[demo.value]
    _planes = [
        {"plane": index, "n_x": p[0], "n_y": p[1], "n_z": p[2], "d_m": p[3]}
        for index, p in enumerate(_segmentation.support_planes.round(4).tolist())
    ]
    mo.vstack(
        [
            mo.md("## Segments"),
            mo.ui.table(
                segment_rows(demo.value, _segmentation, view.poses.get(demo.value)),
                selection=None,
            ),
            mo.md("## Support planes (n.x + d = 0)"),
            mo.ui.table(_planes, selection=None) if _planes else mo.md("none found"),
        ]
    )
    return


if __name__ == "__main__":
    app.run()
