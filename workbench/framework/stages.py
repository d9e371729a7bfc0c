"""What a stage implementation is: the record plugins register, and the interface it builds.

A plugin registers `StageImplementation` records; `factory(**parameters)` builds an object
with the stage's method (`Tracker.track`, `Calibrator.calibrate`, ...). Parameters carry
their default and unit, so the command line, a config file or a notebook can set them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from workbench.model import (
        Calibration,
        MarkerPath,
        PixelTracks,
        Plan,
        PosePath,
        ReplayResult,
        Segmentation,
        TrajectoryBundle,
    )
    from workbench.scene import MarkerSpec, Scene
    from workbench.vision.video import VideoSource

STAGES = (
    "tracker",
    "calibrator",
    "reconstructor",
    "segmenter",
    "bundle_selector",
    "planner",
    "executor",
)
"""The stages in pipeline order."""

DEFAULT_NAMES = {
    "tracker": "kalman-blob",
    "calibrator": "dlt",
    "reconstructor": "triangulate-kabsch",
    "segmenter": "hough-plane",
    "bundle_selector": "energy",
    "planner": "pick-push",
    "executor": "pybullet",
}

ParameterValue = bool | int | float | str


class Progress(Protocol):
    """Told how far long work has got: `done` of `total` steps of the work `label`."""

    def __call__(self, label: str, done: int, total: int) -> None: ...


def no_progress(label: str, done: int, total: int) -> None:
    """A Progress that shows nothing."""


@dataclass(frozen=True)
class Parameter:
    """A tunable parameter of a stage implementation; `unit` is e.g. 'px', 'm', 'deg' or ''."""

    name: str
    default: ParameterValue
    unit: str
    description: str

    def parse(self, text: str) -> ParameterValue:
        """Convert a command-line string to this parameter's type."""
        kind = type(self.default)
        if kind is bool:
            if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(f"parameter '{self.name}' expects true or false, found '{text}'")
            return text.lower() in ("true", "1", "yes")
        try:
            return kind(text)
        except ValueError:
            raise ValueError(
                f"parameter '{self.name}' expects a {kind.__name__}, found '{text}'"
            ) from None


def parameters_of(
    defaults: Mapping[str, ParameterValue], described: Mapping[str, tuple[str, str]]
) -> tuple[Parameter, ...]:
    """Parameters from their defaults (e.g. a settings dataclass's fields) and, per name, a
    (unit, description) pair; every described name must have a default."""
    return tuple(
        Parameter(name, defaults[name], unit, description)
        for name, (unit, description) in described.items()
    )


@dataclass(frozen=True)
class StageImplementation:
    """A named implementation of one stage, as a plugin registers it."""

    name: str
    factory: Callable[..., Any]
    description: str
    parameters: tuple[Parameter, ...] = ()

    def resolve_parameters(self, given: Mapping[str, ParameterValue]) -> dict[str, Any]:
        """Defaults overridden by `given`; an unknown name raises ValueError listing the valid."""
        known = {parameter.name: parameter for parameter in self.parameters}
        unknown = sorted(set(given) - set(known))
        if unknown:
            valid = ", ".join(known) or "none"
            raise ValueError(f"unknown parameter {unknown} for '{self.name}'; valid: {valid}")
        values = {name: parameter.default for name, parameter in known.items()}
        for name, value in given.items():
            values[name] = known[name].parse(value) if isinstance(value, str) else value
        return values

    def create(self, given: Mapping[str, ParameterValue] | None = None) -> Any:
        """Build the stage object with the resolved parameters."""
        return self.factory(**self.resolve_parameters(given or {}))


class Tracker(Protocol):
    """Finds every marker in every frame of one recording."""

    def track(
        self,
        videos: Mapping[str, VideoSource],
        markers: Sequence[MarkerSpec],
        fps: float,
        progress: Progress,
    ) -> PixelTracks: ...


class Calibrator(Protocol):
    """Finds the cameras' DLT coefficients and the robots' frames from the robot grids."""

    def calibrate(self, scene: Scene, progress: Progress) -> Calibration: ...


class Reconstructor(Protocol):
    """Turns pixel tracks into 3D marker positions and object poses."""

    def reconstruct(
        self, tracks: PixelTracks, calibration: Calibration, scene: Scene, progress: Progress
    ) -> tuple[MarkerPath, PosePath]: ...


class Segmenter(Protocol):
    """Cuts one object path into rest, constrained and unconstrained segments."""

    def segment(
        self, poses: PosePath, box_size_m: Sequence[float], progress: Progress
    ) -> Segmentation: ...


class BundleSelector(Protocol):
    """Chooses, among several demonstrations of one task, the one the robot should follow."""

    def select(
        self,
        scene: Scene,
        calibration: Calibration,
        poses: Mapping[str, PosePath],
        progress: Progress,
    ) -> TrajectoryBundle: ...


class Planner(Protocol):
    """Turns a segmented demonstration into robot operations."""

    def plan(
        self,
        scene: Scene,
        calibration: Calibration,
        demo: str,
        poses: PosePath,
        segmentation: Segmentation,
        progress: Progress,
    ) -> Plan: ...


class Executor(Protocol):
    """Replays a plan and compares the outcome with the demonstration."""

    def execute(
        self,
        scene: Scene,
        plan: Plan,
        poses: PosePath,
        segmentation: Segmentation,
        progress: Progress,
    ) -> ReplayResult: ...
