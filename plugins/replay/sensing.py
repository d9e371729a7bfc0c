"""What the replay's closed-loop feedback knows of the carton's pose.

"exact" reads PyBullet's pose of the carton as it stands. "vision" sees it as the workbench's
own vision stage does on the shipped scenes (benchmarks/bench_pose_noise.py, docs/results.md):
one look per camera frame, delivered one frame later (the frame's processing); each look off by
noise of the measured spread and frame-to-frame correlation; and no look at all, the last one
held, when the pose would be lost: only ever while the gripper is within a few centimetres of
the carton, hiding markers, at the rate measured there. The pose is carried from the frame's
time to now by the robot's own hand motion since then (the robot knows where its hand was when
the frame was taken), so the latency and a held look cost what the carton slid in the fingers
meanwhile, as they would on a real cell.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from workbench.api import PluginError
from workbench.simulation.cell import Cell
from workbench_plugins.replay.settings import SENSING_MODES


@dataclass(frozen=True)
class PoseNoise:
    """The vision stage's pose error model: standard deviations per axis of the reference
    robot's frame, their lag-1 autocorrelation from one camera frame to the next (an AR(1)
    process), the camera frame period, the latency in frames, and the pose losses: a look is
    lost with `loss_start` when the last was seen and with `loss_stay` when it was lost, while
    a robot is within `hiding_m` of the carton's surface (never otherwise)."""

    position_sd_m: tuple[float, float, float]
    rotation_sd_rad: tuple[float, float, float]
    position_correlation: float
    rotation_correlation: float
    frame_period_s: float
    latency_frames: int
    hiding_m: float
    loss_start: float
    loss_stay: float


# Measured on the four shipped scenes without robot error (943 frames, 15 fps), pooled:
# python benchmarks/bench_pose_noise.py. Per-demonstration mean errors (calibration bias,
# <= 0.77 mm) are left out: a camera in the loop would see the same bias at the same place.
VISION_NOISE = PoseNoise(
    position_sd_m=(0.26e-3, 0.57e-3, 0.34e-3),
    rotation_sd_rad=tuple(np.radians((0.51, 0.32, 0.35))),
    position_correlation=0.96,
    rotation_correlation=0.92,
    frame_period_s=1 / 15,
    latency_frames=1,
    hiding_m=0.02,
    loss_start=0.0037,
    loss_stay=0.75,
)


@dataclass
class Look:
    """One camera frame's view: the carton's seen pose and every robot's hand then (world)."""

    T_world_from_carton: np.ndarray
    T_world_from_hands: dict[str, np.ndarray] = field(default_factory=dict)


class CartonSensor:
    """The carton's pose as the feedback sees it, in one of SENSING_MODES. `capture` is called
    at every physics step; `T_world_from_carton` gives the pose a robot's feedback steers by."""

    def __init__(
        self,
        cell: Cell,
        mode: str,
        seed: int = 0,
        noise: PoseNoise = VISION_NOISE,
        T_world_from_ref: np.ndarray | None = None,
    ) -> None:
        if mode not in SENSING_MODES:
            raise PluginError(
                f"executor parameter feedback_sensing: expected one of {SENSING_MODES}, found "
                f"{mode!r}; check --set executor.feedback_sensing or the run's configuration"
            )
        self.cell = cell
        self.mode = mode
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.R_world_from_ref = np.eye(3) if T_world_from_ref is None else T_world_from_ref[:3, :3]
        self.frame = -1  # the last camera frame captured
        self.error: np.ndarray | None = None  # position (m), rotation vector (rad); ref frame
        self.lost = False
        self.pending: list[Look | None] = []  # captured, not yet delivered, oldest first
        self.seen: Look | None = None  # the last delivered look

    def capture(self, time_s: float) -> None:
        """Take the camera frame due at `time_s`, if one is, and deliver the one whose latency
        has passed."""
        if self.mode == "exact":
            return
        frame = int(np.floor(time_s / self.noise.frame_period_s + 1e-9))
        if frame <= self.frame:
            return
        self.frame = frame
        look = self._look()
        if self.seen is None:  # the carton rests in view before the replay begins
            self.seen = look
        self.pending.append(look)
        if len(self.pending) > self.noise.latency_frames:
            self.seen = self.pending.pop(0) or self.seen

    def T_world_from_carton(self, robot: str) -> np.ndarray:
        """The carton's pose (world) for `robot`'s feedback: exact, or the last delivered look
        carried along by the robot's hand motion since that frame was taken."""
        if self.mode == "exact" or self.seen is None:
            return self.cell.T_world_from_carton()
        then = self.seen.T_world_from_hands[robot]
        now = self.cell.T_world_from_hand(robot)
        return now @ np.linalg.inv(then) @ self.seen.T_world_from_carton

    def _look(self) -> Look | None:
        """This frame's view, noise drawn; None when the pose is lost."""
        self._draw_error()
        hidden = self._gripper_near()
        chance = self.noise.loss_stay if self.lost else self.noise.loss_start
        self.lost = hidden and self.seen is not None and self.rng.random() < chance
        if self.lost:
            return None
        seen = self.cell.T_world_from_carton()
        seen[:3, 3] += self.R_world_from_ref @ self.error[:3]
        rotation = Rotation.from_rotvec(self.R_world_from_ref @ self.error[3:])
        seen[:3, :3] = rotation.as_matrix() @ seen[:3, :3]
        hands = {name: self.cell.T_world_from_hand(name) for name in self.cell.robots}
        return Look(seen, hands)

    def _draw_error(self) -> None:
        """The next step of the AR(1) error (its first draw from the stationary spread)."""
        noise = self.noise
        sd = np.array([*noise.position_sd_m, *noise.rotation_sd_rad])
        rho = np.repeat([noise.position_correlation, noise.rotation_correlation], 3)
        fresh = sd * self.rng.standard_normal(6)
        if self.error is None:
            self.error = fresh
        else:
            self.error = rho * self.error + np.sqrt(1 - rho**2) * fresh

    def _gripper_near(self) -> bool:
        """Whether any robot is within `hiding_m` of the carton's surface."""
        return any(
            p.getClosestPoints(
                robot.body,
                self.cell.carton,
                self.noise.hiding_m,
                physicsClientId=self.cell.client,
            )
            for robot in self.cell.robots.values()
        )
