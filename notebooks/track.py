"""Tracking: a saved run's pixel tracks on the video, per camera, frame by frame.

marimo edit notebooks/track.py -- --run RUN_DIR
python notebooks/track.py --run RUN_DIR     (no --run: makes a run of push_pick_push)
"""

import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium")

with app.setup:
    import marimo as mo

    from workbench.report.notebook import open_run, run_field, show
    from workbench.report.tracking import tracking_pictures, tracking_rows


@app.cell
def _():
    mo.md("""
    # Tracking

    Each marker's pixel in each camera: **circle** where the tracker detected it,
    **square** where the Kalman filter's prediction stands in (occluded or not found).
    """)
    return


@app.cell
def _():
    run_text = run_field(mo, "push_pick_push")
    mo.output.replace(run_text)
    return (run_text,)


@app.cell
def _(run_text):
    view = open_run(mo, run_text.value, "push_pick_push", ["tracker"], "track")
    mo.stop(not view.tracks, mo.md(f"**{view.root} has no tracks** (run the tracker first)."))
    mo.md(f"Run `{view.root}`, scene `{view.scene.root if view.scene else view.scene_problem}`")
    return (view,)


@app.cell
def _(view):
    demo = mo.ui.dropdown(list(view.tracks), value=next(iter(view.tracks)), label="demonstration")
    mo.output.replace(demo)
    return (demo,)


@app.cell
def _(demo, view):
    tracks = view.tracks[demo.value]
    frame = mo.ui.slider(
        0,
        tracks.frame_count - 1,
        value=tracks.frame_count // 3,
        label="frame",
        show_value=True,
        full_width=True,
    )
    zoom = mo.ui.checkbox(value=True, label="zoom to the markers")
    mo.hstack([frame, zoom])
    return frame, tracks, zoom


@app.cell
def _(demo, frame, view, zoom):
    mo.stop(view.scene is None, mo.md(f"No video: {view.scene_problem}"))
    show(mo, tracking_pictures(view, demo.value, frame.value, 60.0 if zoom.value else 0.0))
    return


@app.cell
def _(demo, tracks):
    mo.vstack(
        [
            mo.md(f"**Visible fraction** (all cameras and markers): {tracks.visible.mean():.3f}"),
            mo.ui.table(tracking_rows(demo.value, tracks), selection=None),
        ]
    )
    return


if __name__ == "__main__":
    app.run()
