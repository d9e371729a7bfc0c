"""Report: a read-only view of one run folder, every figure it has files for, and its metrics.

    workbench report RUN_DIR      (RUN_DIR/report/index.html, viewable without network)
    marimo export html notebooks/report.py -o report.html -- --run RUN_DIR
    python notebooks/report.py --run RUN_DIR     (no --run: makes a run of push_pick_push)
    python notebooks/report.py --run RUN_DIR --compare OTHER_RUN     (two planners compared)

Tables are Markdown (static HTML in the export); figures are matplotlib PNG images.
"""

import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium", app_title="Workbench run report")

with app.setup:
    import sys
    from pathlib import Path

    import marimo as mo

    sys.path.insert(0, str(Path(__file__).resolve().parent))  # notebooks/figures.py
    import figures


@app.cell
def _():
    _given = str(figures.cli_path(mo.cli_args().get("run")) or "")
    view = figures.open_run(mo, _given, "push_pick_push", figures.STAGES, "report")
    _scene = (
        f"`{view.scene.name}` (`{view.scene.root}`): cameras {', '.join(view.scene.camera_names)}"
        f" at {view.scene.fps:g} fps; robots {', '.join(view.scene.robots)} (reference "
        f"`{view.scene.reference_robot}`); demonstrations {', '.join(view.scene.demonstrations)}"
        if view.scene is not None
        else f"not readable: {view.scene_problem}"
    )
    _versions = ", ".join(f"{k} {v}" for k, v in view.record.get("versions", {}).items())
    mo.md(
        f"""
        # Run report

        - **Run:** `{view.root}`, started {view.record.get("started", "?")}
        - **Scene:** {_scene}
        - **Versions:** {_versions or "not recorded"}
        """
    )
    return (view,)


@app.cell
def _(view):
    _table = figures.markdown_table(figures.stage_rows(view.record))
    _missing = ", ".join(f"`{stage}`" for stage in figures.missing_stages(view.record))
    _note = f"\n\nNot in this run (no files, nothing shown): {_missing}." if _missing else ""
    mo.md(f"## Stages: plugins and parameters\n\n{_table}{_note}")
    return


@app.cell
def _(view):
    with mo.status.spinner(title="Grading against the tolerances"):
        _rows = figures.metric_rows(view)
    _truth = (
        "graded against the scene's `truth/`"
        if view.scene is not None and (view.scene.root / "truth").is_dir()
        else "no `truth/` in the scene: only the run's own figures"
    )
    mo.md(f"## Metrics\n\n{_truth}.\n\n{figures.markdown_table(_rows)}")
    return


@app.cell
def _(view):
    _compared = figures.cli_path(mo.cli_args().get("compare"))
    mo.stop(_compared is None)
    _other = figures.load_run(_compared)
    _table = figures.markdown_table(figures.comparison_rows({"this run": view, "compared": _other}))
    _intro = (
        f"This run `{view.root}` and the compared run `{_other.root}`, per demonstration: the "
        "final error (position / orientation) against the true and the reconstructed goal, "
        "the largest of the segments' mean path deviations, the largest slip, the plan's "
        "duration, and the final error against the demonstrated goal graded against "
        f"{figures.TOLERANCES['replay_position_mm']} mm and "
        f"{figures.TOLERANCES['replay_orientation_deg']} degrees."
    )
    mo.md(f"## Compared with another run\n\n{_intro}\n\n{_table}")
    return


@app.cell
def _(view):
    mo.stop(view.calibration is None or view.scene is None)
    with mo.status.spinner(title="Calibration figures (finding the grid markers again)"):
        _pictures = figures.calibration_pictures(view, figures.calibration_grids(view))
    mo.vstack(
        [
            mo.md("## Calibration"),
            figures.show(mo, _pictures),
            mo.md(figures.markdown_table(figures.calibration_rows(view.calibration))),
        ]
    )
    return


@app.cell
def _(view):
    mo.stop(not view.tracks or view.scene is None)
    _parts = [mo.md("## Tracking")]
    for _demo, _tracks in view.tracks.items():
        _parts += [
            mo.md(f"### {_demo}: visible fraction {_tracks.visible.mean():.3f}"),
            figures.show(mo, figures.tracking_pictures(view, _demo, _tracks.frame_count // 3)),
        ]
    mo.vstack(_parts)
    return


@app.cell
def _(view):
    mo.stop(not view.poses)
    _parts = [mo.md("## Object path and segments")]
    for _demo in view.poses:
        _parts += [mo.md(f"### {_demo}"), figures.show(mo, figures.segment_pictures(view, _demo))]
        if _demo in view.segmentations:
            _rows = figures.segment_rows(_demo, view.segmentations[_demo], view.poses[_demo])
            _parts.append(mo.md(figures.markdown_table(_rows)))
    mo.vstack(_parts)
    return


@app.cell
def _(view):
    mo.stop(view.bundle is None)
    mo.vstack(
        [
            mo.md(f"## Trajectory bundle: selected `{view.bundle.selected}`"),
            figures.show(mo, figures.bundle_pictures(view.bundle)),
            mo.md(figures.markdown_table(figures.bundle_rows(view.bundle))),
        ]
    )
    return


@app.cell
def _(view):
    mo.stop(view.bundle is None or not view.bundle.components or view.scene is None)
    with mo.status.spinner(title="Grasp and release from the hand's opening"):
        _openings = [
            picture
            for demo in figures.hand_demos(view)
            for picture in figures.opening_pictures(view, demo)
        ]
    mo.vstack(
        [
            mo.md("## Hand trajectory bundle and gripper opening"),
            figures.show(mo, figures.hand_bundle_pictures(view.bundle)),
            figures.show(mo, _openings),
        ]
    )
    return


@app.cell
def _(view):
    mo.stop(not view.plans)
    _parts = [mo.md("## Plan")]
    for _demo, _plan in view.plans.items():
        _parts += [
            mo.md(f"### {_demo}: robots {', '.join(_plan.robots)}"),
            figures.show(mo, figures.plan_pictures(view, _demo)),
            mo.md(figures.markdown_table(figures.plan_rows(_plan))),
        ]
    mo.vstack(_parts)
    return


@app.cell
def _(view):
    mo.stop(not view.replays and not view.problems)
    _parts = [mo.md("## Replay")]
    _parts += [mo.md(f"- `{path}`: {text}") for path, text in view.problems.items()]
    for _demo, _replay in view.replays.items():
        _parts += [
            mo.md(f"### {_demo}"),
            figures.show(mo, figures.replay_pictures(view, _demo)),
            mo.md(figures.markdown_table(figures.replay_rows(_replay))),
        ]
    mo.vstack(_parts)
    return


if __name__ == "__main__":
    app.run()
