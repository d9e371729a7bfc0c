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
    import marimo as mo

    from workbench.framework.table import STAGES
    from workbench.grading.metrics import metric_rows
    from workbench.report.bundle import (
        bundle_pictures,
        bundle_rows,
        hand_bundle_pictures,
        opening_pictures,
    )
    from workbench.report.calibration import (
        NO_GRIDS,
        calibration_grids,
        calibration_pictures,
        calibration_rows,
    )
    from workbench.report.drawing import markdown_table
    from workbench.report.notebook import (
        damaged_section,
        notes,
        open_run,
        problem_notes,
        show,
    )
    from workbench.report.plan import plan_pictures, plan_rows
    from workbench.report.replay import (
        comparison_intro,
        comparison_rows,
        replay_pictures,
        replay_rows,
    )
    from workbench.report.runs import cli_path, load_run, missing_stages, stage_rows
    from workbench.report.segmentation import segment_pictures, segment_rows
    from workbench.report.tracking import tracking_pictures

    PATH_STAGES = ("reconstructor", "segmenter")  # the object path's section


@app.cell
def _():
    _given = str(cli_path(mo.cli_args().get("run")) or "")
    view = open_run(mo, _given, "push_pick_push", STAGES, "report")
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
    _table = markdown_table(stage_rows(view.record))
    _missing = ", ".join(f"`{stage}`" for stage in missing_stages(view.record))
    _note = f"\n\nNot in this run (no files, nothing shown): {_missing}." if _missing else ""
    mo.vstack(
        [mo.md(f"## Stages: plugins and parameters\n\n{_table}{_note}"), problem_notes(mo, view)]
    )
    return


@app.cell
def _(view):
    with mo.status.spinner(title="Grading against the tolerances"):
        _rows = metric_rows(view)
    _truth = (
        "graded against the scene's `truth/`"
        if view.scene is not None and (view.scene.root / "truth").is_dir()
        else "no `truth/` in the scene: only the run's own figures"
    )
    mo.md(f"## Metrics\n\n{_truth}.\n\n{markdown_table(_rows)}")
    return


@app.cell
def _(view):
    _compared = cli_path(mo.cli_args().get("compare"))
    mo.stop(_compared is None)
    _other = load_run(_compared)
    _table = markdown_table(comparison_rows({"this run": view, "compared": _other}))
    mo.md(f"## Compared with another run\n\n{comparison_intro(view, _other)}\n\n{_table}")
    return


@app.cell
def _(view):
    mo.stop(view.scene is None)
    mo.stop(view.calibration is None, damaged_section(mo, "Calibration", view, "calibrator"))
    _grids = calibration_grids(view.calibration)
    mo.vstack(
        [
            mo.md("## Calibration"),
            notes(mo, [] if _grids else [f"No grid figures: {NO_GRIDS}."]),
            show(mo, calibration_pictures(view, _grids)),
            mo.md(markdown_table(calibration_rows(view.calibration))),
        ]
    )
    return


@app.cell
def _(view):
    mo.stop(view.scene is None)
    mo.stop(not view.tracks, damaged_section(mo, "Tracking", view, "tracker"))
    _parts = [mo.md("## Tracking"), problem_notes(mo, view, "tracker")]
    for _demo, _tracks in view.tracks.items():
        _parts += [
            mo.md(f"### {_demo}: visible fraction {_tracks.visible.mean():.3f}"),
            show(mo, tracking_pictures(view, _demo, _tracks.frame_count // 3)),
        ]
    mo.vstack(_parts)
    return


@app.cell
def _(view):
    mo.stop(not view.poses, damaged_section(mo, "Object path and segments", view, *PATH_STAGES))
    _parts = [mo.md("## Object path and segments"), problem_notes(mo, view, *PATH_STAGES)]
    for _demo in view.poses:
        _parts += [mo.md(f"### {_demo}"), show(mo, segment_pictures(view, _demo))]
        if _demo in view.segmentations:
            _rows = segment_rows(_demo, view.segmentations[_demo], view.poses[_demo])
            _parts.append(mo.md(markdown_table(_rows)))
    mo.vstack(_parts)
    return


@app.cell
def _(view):
    mo.stop(view.bundle is None, damaged_section(mo, "Trajectory bundle", view, "bundle_selector"))
    mo.vstack(
        [
            mo.md(f"## Trajectory bundle: selected `{view.bundle.selected}`"),
            show(mo, bundle_pictures(view.bundle)),
            mo.md(markdown_table(bundle_rows(view.bundle))),
        ]
    )
    return


@app.cell
def _(view):
    mo.stop(view.bundle is None or not view.bundle.components or view.scene is None)
    _openings, _left_out = opening_pictures(view)
    mo.vstack(
        [
            mo.md("## Hand trajectory bundle and gripper opening"),
            show(mo, hand_bundle_pictures(view.bundle)),
            show(mo, _openings),
            notes(mo, _left_out),
        ]
    )
    return


@app.cell
def _(view):
    mo.stop(not view.plans, damaged_section(mo, "Plan", view, "planner"))
    _parts = [mo.md("## Plan"), problem_notes(mo, view, "planner")]
    for _demo, _plan in view.plans.items():
        _parts += [
            mo.md(f"### {_demo}: robots {', '.join(_plan.robots)}"),
            show(mo, plan_pictures(view, _demo)),
            mo.md(markdown_table(plan_rows(_plan))),
        ]
    mo.vstack(_parts)
    return


@app.cell
def _(view):
    mo.stop(not view.replays, damaged_section(mo, "Replay", view, "executor"))
    _parts = [mo.md("## Replay"), problem_notes(mo, view, "executor")]
    for _demo, _replay in view.replays.items():
        _parts += [
            mo.md(f"### {_demo}"),
            show(mo, replay_pictures(view, _demo)),
            mo.md(markdown_table(replay_rows(_replay))),
        ]
    mo.vstack(_parts)
    return


if __name__ == "__main__":
    app.run()
