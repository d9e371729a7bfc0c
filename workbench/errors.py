"""The exceptions the workbench raises on bad input; each names what is wrong."""

from __future__ import annotations

from pathlib import Path


class Terminated(KeyboardInterrupt):
    """The process was asked to stop (SIGTERM): unwound like an interrupt."""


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


class StageInputError(WorkbenchError):
    """A stage cannot do its work on the input it was given (no marker found in a camera, too
    few grid points, no frame posed); raised by stage implementations, its message says what
    was found and what to check. The pipeline adds the stage, the implementation and the
    demonstration (`StageError`)."""


class MalformedOutputError(WorkbenchError):
    """A stage implementation returned a record that breaks the stage's contract (a wrong
    shape, camera or marker names, frame count, non-finite values); the message says which
    field and what was expected."""


class StageError(WorkbenchError):
    """A stage failed on its input, or its implementation returned malformed output: names
    the stage, the implementation, the demonstration (when one) and what to check."""

    def __init__(
        self, stage: str, implementation: str, problem: str, demo: str | None = None
    ) -> None:
        self.stage = stage
        self.implementation = implementation
        self.problem = problem
        self.demo = demo
        where = f"{stage} '{implementation}'" + (f", demonstration '{demo}'" if demo else "")
        super().__init__(f"{where}: {problem}")


def in_demonstration(error: WorkbenchError, demo: str) -> WorkbenchError:
    """`error`, marked as raised while working on demonstration `demo` (the first mark
    stands); `StageError` reads it."""
    if getattr(error, "demo", None) is None:
        error.demo = demo  # type: ignore[attr-defined]
    return error
