"""The exceptions the workbench raises on bad input; each names what is wrong."""

from __future__ import annotations

from pathlib import Path


class WorkbenchError(Exception):
    """Base of every error the command line reports as one clear message."""


class SceneError(WorkbenchError):
    """A scene file is missing, malformed or inconsistent."""

    def __init__(self, file: Path | str, problem: str, field: str | None = None) -> None:
        self.file = Path(file)
        self.field = field
        self.problem = problem
        where = f"{self.file}" + (f", field '{field}'" if field else "")
        super().__init__(f"{where}: {problem}")


class DataFileError(WorkbenchError):
    """A saved stage output (run folder file) is missing or malformed."""


class PluginError(WorkbenchError):
    """A stage implementation cannot be found or used."""


class StageNotInstalledError(PluginError):
    """No plugin provides any implementation of a stage."""

    def __init__(self, stage: str) -> None:
        self.stage = stage
        super().__init__(
            f"no implementation of stage '{stage}' installed: install a plugin that "
            f"provides the hook workbench_{stage}s() (see `workbench plugins`)"
        )


class UnknownImplementationError(PluginError):
    """A stage implementation was asked for by a name nobody registered."""

    def __init__(self, stage: str, name: str, valid: list[str]) -> None:
        self.stage = stage
        self.name = name
        self.valid = valid
        listing = ", ".join(valid) if valid else "none installed"
        super().__init__(f"unknown {stage} '{name}'; valid names: {listing}")


class PlanningError(WorkbenchError):
    """No feasible robot motion was found; the message names the segment, robot and check."""
