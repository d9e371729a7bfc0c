"""Where the shipped sample scenes are found."""

from __future__ import annotations

from pathlib import Path

import workbench

SAMPLE_DATA = "sample_data"


def sample_data_dir(*near: Path | None) -> Path | None:
    """The folder of the shipped scenes, `sample_data/`: beside one of `near` (a clone's
    root, say), in the working folder, or beside the sources the package runs from (an
    editable install); None when none has it."""
    sources = Path(workbench.__file__).resolve().parents[1]
    for base in (*(folder for folder in near if folder is not None), Path.cwd(), sources):
        if (base / SAMPLE_DATA).is_dir():
            return base / SAMPLE_DATA
    return None
