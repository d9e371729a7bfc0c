"""Batch: every scene of a `workbench batch` folder, its figures and the spread of its errors.

marimo edit notebooks/batch.py -- --runs RUNS
python notebooks/batch.py --runs RUNS     (RUNS: the --out folder of `workbench batch`)
"""

import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium")

with app.setup:
    from pathlib import Path

    import marimo as mo

    from workbench.report.batch import read_batch, replay_error_picture, table_rows
    from workbench.report.notebook import show
    from workbench.report.runs import cli_path


@app.cell
def _():
    mo.md("""
    # Batch

    One row per scene of a `workbench batch` folder (RUNS/batch.json): its status, the
    attempts its run took, each stage's seconds and the headline figures; click a column's
    header to sort by it. Below, the distribution of the replays' final errors.
    """)
    return


@app.cell
def _():
    runs_text = mo.ui.text(
        value=str(cli_path(mo.cli_args().get("runs")) or ""),
        placeholder="the batch folder (RUNS) of `workbench batch SCENES --out RUNS`",
        label="batch folder",
        full_width=True,
    )
    mo.output.replace(runs_text)
    return (runs_text,)


@app.cell
def _(runs_text):
    runs = Path(runs_text.value)
    mo.stop(
        not runs_text.value or not (runs / "batch.json").is_file(),
        mo.md(f"**No batch.json in `{runs_text.value}`**: run `workbench batch` first."),
    )
    batch = read_batch(runs)
    counts = ", ".join(f"{count} {status}" for status, count in batch["counts"].items())
    mo.md(f"Batch `{runs}`: {len(batch['scenes'])} scenes, {counts}")
    return (batch,)


@app.cell
def _(batch):
    mo.ui.table(table_rows(batch), selection=None, page_size=25)
    return


@app.cell
def _(batch):
    picture = replay_error_picture(batch)
    mo.stop(picture is None, mo.md("_No scene of this batch was replayed._"))
    show(mo, [picture])
    return


if __name__ == "__main__":
    app.run()
