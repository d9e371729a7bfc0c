"""Bundle selector `energy`: the demonstrations of one task aligned by arc length, and the one of
least energy cost sum_k |x_k - x_(k-1)|^2 among those a robot can follow. See docs/bundle.md."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from workbench.framework.stages import Parameter, Progress
from workbench.model import BundleMember, Calibration, MarkerPath, PosePath, TrajectoryBundle
from workbench.robotics.limits import FeasibilityLimits
from workbench.scene import Scene
from workbench.trajectory.align import (
    align_paths,
    energy_cost_m2,
    lost_frames,
    mean_and_envelope,
)

if TYPE_CHECKING:
    from workbench.robotics.feasibility import FeasibilityChecker, PathCheck


def reason_of(checks: list[PathCheck]) -> str:
    """One line: the feasible robot and its least manipulability, or each robot's failure."""
    last = checks[-1]
    if last.feasible:
        return f"robot '{last.robot}', min manipulability {last.min_manipulability:.4f}"
    return "; ".join(f"robot '{check.robot}': {check.reason}" for check in checks)


def bridged_note(lost: int) -> str:
    """What the reason declares about frames the cost bridged, if any."""
    return f"; cost bridges {lost} lost frames, ranked after complete members" if lost else ""


def chosen(members: list[BundleMember], lost: Mapping[str, int]) -> str | None:
    """The cheapest feasible member, those with lost frames after complete ones; None when
    no member is feasible."""
    feasible = [member for member in members if member.feasible]
    ranked = sorted(feasible, key=lambda member: (lost[member.demo] > 0, member.cost_m2))
    return ranked[0].demo if ranked else None


Verdict = Callable[["FeasibilityChecker", str], tuple[bool, str]]
"""Whether the robots (a checker of them) can follow a member (by name), and the reason."""
Poses = Mapping[str, PosePath]
Markers = Mapping[str, MarkerPath]


@dataclass
class MemberPaths:
    """What a selector bundles: progress samples [K] and each member's path resampled on them
    [N, K, 3]; by member name, its lost frames, its cost (m^2, computed when asked) and the
    robots' verdict; each component's resampled paths [N, K, 3] by name; the label of the
    checks' progress."""

    samples: np.ndarray
    resampled: np.ndarray
    lost: Mapping[str, int]
    costs: Mapping[str, Callable[[], float]]
    verdict: Verdict
    components: Mapping[str, np.ndarray] | None = None
    task: str = "checking bundle members"


class EnergySelector:
    """The `energy` bundle selector, and the library of every selector like it: a selector of
    other paths (e.g. `hand-energy`'s hand markers) supplies its `paths`; `robots`,
    `members` and `bundle` are the steps it shares."""

    def __init__(
        self, sample_count: int, alignment_step_m: float, any_robot: bool, **limits: float
    ) -> None:
        self.sample_count = sample_count
        self.alignment_step_m = alignment_step_m
        self.any_robot = any_robot
        self.limits = FeasibilityLimits(**limits)

    def select(
        self,
        scene: Scene,
        calibration: Calibration,
        poses: Mapping[str, PosePath],
        progress: Progress,
        markers: Mapping[str, MarkerPath] | None = None,
    ) -> TrajectoryBundle:
        """Align the demonstrations' paths (`paths`), cost each, check each against the robots,
        pick the best: the cheapest feasible member, those with lost frames (an estimated
        cost) last."""
        paths = self.paths(scene, poses, markers)
        members = self.members(scene, calibration, paths, progress)
        return bundle(members, paths.samples, paths.resampled, paths.lost, paths.components)

    def paths(self, scene: Scene, poses: Poses, markers: Markers | None) -> MemberPaths:
        """The object's paths: a member's cost is their energy, its verdict the robots'
        following its poses."""
        paths = {name: poses[name].positions_m for name in poses}
        samples, resampled = self.aligned(list(paths.values()))

        def verdict(checker: FeasibilityChecker, name: str) -> tuple[bool, str]:
            checks = checker.check(poses[name])
            return checks[-1].feasible, reason_of(checks)

        return MemberPaths(
            samples,
            resampled,
            {name: lost_frames(path) for name, path in paths.items()},
            {name: partial(energy_cost_m2, path) for name, path in paths.items()},
            verdict,
        )

    def aligned(self, paths_m: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Progress samples [K] and the paths [F, 3] resampled on them [N, K, 3]."""
        return align_paths(paths_m, self.sample_count, self.alignment_step_m)

    def robots(self, scene: Scene, calibration: Calibration) -> dict[str, tuple[Path, np.ndarray]]:
        """URDF and T_ref_from_robot of the robots to try: the reference robot first."""
        others = [name for name in scene.robots if name != scene.reference_robot]
        names = [scene.reference_robot] + (others if self.any_robot else [])
        return {
            name: (scene.robots[name].urdf, calibration.robots[name].T_ref_from_robot)
            for name in names
            if name in calibration.robots
        }

    def members(
        self, scene: Scene, calibration: Calibration, paths: MemberPaths, progress: Progress
    ) -> list[BundleMember]:
        """Each member (the names of `paths.costs`) with its cost (m^2) and the robots'
        verdict; the reason declares the frames (`paths.lost`) its cost bridged."""
        from workbench.robotics.feasibility import FeasibilityChecker  # loads PyBullet

        members = []
        grippers = {name: robot.gripper for name, robot in scene.robots.items()}
        with FeasibilityChecker(self.robots(scene, calibration), self.limits, grippers) as checker:
            for done, (name, cost) in enumerate(paths.costs.items()):
                progress(paths.task, done, len(paths.costs))
                feasible, reason = paths.verdict(checker, name)
                note = bridged_note(paths.lost[name])
                members.append(BundleMember(name, cost(), feasible, reason + note))
        progress(paths.task, len(paths.costs), len(paths.costs))
        return members


def bundle(
    members: list[BundleMember],
    samples: np.ndarray,
    resampled: np.ndarray,
    lost: Mapping[str, int],
    components: Mapping[str, np.ndarray] | None = None,
) -> TrajectoryBundle:
    """The bundle of the members and their aligned paths [N, K, 3] (and of each component's,
    by name), its mean and envelope, the chosen member (`chosen`)."""
    mean, envelope = mean_and_envelope(resampled)
    parts = dict(components or {})
    return TrajectoryBundle(
        members,
        samples,
        resampled,
        mean,
        envelope,
        chosen(members, lost),
        list(parts),
        np.stack(list(parts.values())) if parts else None,
    )


_LIMITS = FeasibilityLimits()
PARAMETERS = (
    Parameter("sample_count", 100, "", "progress samples of the aligned bundle", low=2),
    Parameter(
        "alignment_step_m", 0.005, "m", "arc length measured between points this far apart", above=0
    ),
    Parameter("any_robot", True, "", "try every calibrated robot, not only the reference one"),
    Parameter(
        "min_manipulability",
        _LIMITS.min_manipulability,
        "",
        "least Yoshikawa index sqrt(det(J J^T)) allowed along the path",
        low=0,
    ),
    Parameter(
        "position_tolerance_m",
        _LIMITS.position_tolerance_m,
        "m",
        "largest IK position error accepted (checked by FK)",
        above=0,
    ),
    Parameter(
        "angle_tolerance_deg",
        _LIMITS.angle_tolerance_deg,
        "deg",
        "largest IK orientation error accepted (checked by FK)",
        above=0,
    ),
    Parameter(
        "joint_margin_rad",
        _LIMITS.joint_margin_rad,
        "rad",
        "a joint closer than this to a limit hits it",
        low=0,
    ),
    Parameter("max_iterations", _LIMITS.max_iterations, "", "IK iterations per pass", low=1),
    Parameter("residual_m", _LIMITS.residual_m, "m", "IK stops below this residual", above=0),
    Parameter(
        "step_m", _LIMITS.step_m, "m", "check a grasp each time the object moved this far", above=0
    ),
    Parameter("step_deg", _LIMITS.step_deg, "deg", "... or turned this far", above=0),
)

DESCRIPTION = (
    "least energy sum |x_k - x_(k-1)|^2 among members a robot can follow (IK, limits, "
    "manipulability)"
)
