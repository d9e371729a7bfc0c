"""Trajectory bundles: several demonstrations of one task, aligned by progress along the path."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from workbench.model.codec import Record, array_field


@dataclass(eq=False)
class BundleMember(Record):
    """One demonstration of a bundle: its energy cost and whether the robot can follow it."""

    demo: str
    cost_m2: float
    feasible: bool
    reason: str = ""


@dataclass(eq=False)
class TrajectoryBundle(Record):
    """Several demonstrations of one task, aligned by progress along the path.

    `member_positions_m` is [member, sample, xyz] on the common progress samples; `mean_m`
    and `envelope_m` (the largest distance of any member from the mean) summarise the bundle.
    `selected` names the chosen member, None when no member is feasible. A bundle of hand
    trajectories also holds one bundle per hand marker: `components` names them and
    `component_positions_m` is [component, member, sample, xyz] (each aligned on its own arc
    length); a member is a demonstration, all its components together.
    """

    members: list[BundleMember]
    progress: np.ndarray = array_field(float, (-1,))
    member_positions_m: np.ndarray = array_field(float, (-1, -1, 3))
    mean_m: np.ndarray = array_field(float, (-1, 3))
    envelope_m: np.ndarray = array_field(float, (-1,))
    selected: str | None = None
    components: list[str] = field(default_factory=list)
    component_positions_m: np.ndarray | None = array_field(float, (-1, -1, -1, 3), optional=True)

    def check(self) -> None:
        names = [member.demo for member in self.members]
        if not names or len(self.progress) == 0:
            raise ValueError("TrajectoryBundle: expected at least one member and one sample")
        if self.selected is not None and self.selected not in names:
            raise ValueError(f"TrajectoryBundle.selected: '{self.selected}' is not a member")
        if self.member_positions_m.shape[:2] != (len(names), len(self.progress)):
            raise ValueError("TrajectoryBundle.member_positions_m: expected members x samples")
        shape = (len(self.components), len(names), len(self.progress))
        found = None if self.component_positions_m is None else self.component_positions_m.shape
        if self.components and (found is None or found[:3] != shape):
            raise ValueError(
                "TrajectoryBundle.component_positions_m: expected components x members x samples"
            )
