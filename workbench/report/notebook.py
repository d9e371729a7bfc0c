"""The controls every stage notebook opens with. marimo is passed in as `mo`: the package
never imports it."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from workbench.framework.pipeline import StageChoice
from workbench.report.drawing import Picture
from workbench.report.runs import (
    RunView,
    cli_path,
    load_run,
    resolve_run,
    throttled_progress,
)
from workbench.scene.samples import sample_data_dir


def notebook_root(mo: Any) -> Path | None:
    """The folder above the running notebook's (a clone's root), or None outside a notebook."""
    folder = mo.notebook_dir()
    return None if folder is None else Path(folder).parent


def show(mo: Any, pictures: Iterable[Picture]) -> Any:
    """Figures side by side, wrapping; alt texts name them in the exported HTML."""
    return mo.hstack([mo.image(data, alt=alt) for data, alt in pictures], wrap=True)


def notes(mo: Any, lines: Iterable[str]) -> Any:
    """Figures left out, one line each (nothing when none)."""
    return mo.md("\n".join(f"- _{line}_" for line in lines))


def file_problems(view: RunView, *stages: str) -> dict[str, str]:
    """The missing or unreadable files of `stages` (all stages when none given), by path."""
    if not stages:
        return dict(view.problems)
    return {path: text for stage in stages for path, text in view.stage_problems(stage).items()}


def problem_notes(mo: Any, view: RunView, *stages: str) -> Any:
    """A danger callout listing the missing or unreadable files of `stages` (all when none
    given), each with what is wrong; nothing when there are none."""
    problems = file_problems(view, *stages)
    if not problems:
        return mo.md("")
    lines = "\n".join(f"- `{path}`: {text}" for path, text in problems.items())
    title = "**Missing or unreadable files** (what rests on them is not shown or graded):"
    return mo.callout(mo.md(f"{title}\n\n{lines}"), kind="danger")


def damaged_section(mo: Any, title: str, view: RunView, *stages: str) -> Any:
    """A section with nothing to draw: its heading and its stages' missing or unreadable
    files; None (no output) when the stages have none, i.e. did not run."""
    if not file_problems(view, *stages):
        return None
    return mo.vstack([mo.md(f"## {title}"), problem_notes(mo, view, *stages)])


def run_field(mo: Any, default_scene: str) -> Any:
    """The run-folder text field, filled from `--run` on the command line."""
    return mo.ui.text(
        value=str(cli_path(mo.cli_args().get("run")) or ""),
        placeholder=f"empty: a run of sample_data/{default_scene} made by this notebook",
        label="run folder",
        full_width=True,
    )


def open_run(
    mo: Any,
    given: str,
    default_scene: str,
    stages: Iterable[str],
    purpose: str,
    choices: Mapping[str, StageChoice] | None = None,
) -> RunView:
    """The run folder typed in `given`, or one this notebook makes of the shipped scene
    `default_scene` (with `choices` of implementations), loaded, with a spinner."""
    samples = sample_data_dir(notebook_root(mo)) or Path("sample_data")
    with mo.status.spinner(title="Loading the run") as spinner:
        run_dir = resolve_run(
            given,
            samples / default_scene,
            stages,
            purpose,
            throttled_progress(lambda text: spinner.update(subtitle=text)),
            choices,
        )
        return load_run(run_dir)
