"""The gripper the demonstrator's hand stands for, from the wrist, thumb and index markers.

The hand frame: origin midway between the thumb and index fingertips (the tool point), y from
the thumb towards the index finger (the closing axis), z up towards the back of the hand, x
forwards. The gripper-equivalent of a frame is

- the tool point: the fingertips' midpoint;
- the approach axis: the unit vector from the wrist marker towards the tool point;
- the closing axis: y;
- the opening: the distance between the fingertips' surfaces (what a parallel gripper's
  fingers would span).

Markers sit beside the fingertips, not on them; `HandGeometry` says where (defaults: the
simulated hand of `workbench.simulation`, docs/simulation.md), so that the tool point and the
opening come out of the marker positions. A hand marker hidden for at most `max_gap_frames`
frames is bridged along the chord (`workbench.trajectory.gaps.filled_positions`, which says why
the hand's markers are not bridged by the minimum-jerk path) and the frame flagged `held`; longer
gaps leave the frame without a gripper.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from workbench.model import MarkerPath
from workbench.scene.specs import HandGeometry
from workbench.trajectory.gaps import filled_positions

HAND_MARKERS = ("wrist", "thumb", "index")


@dataclass(frozen=True)
class GripperPath:
    """The gripper-equivalent per frame, reference frame: tool point [F, 3], approach and
    closing axes [F, 3] (unit), opening [F] (m); `valid` where all three markers were known,
    `held` where one of them was interpolated across a short gap."""

    frames: np.ndarray
    tool_m: np.ndarray
    approach: np.ndarray
    closing: np.ndarray
    opening_m: np.ndarray
    valid: np.ndarray
    held: np.ndarray


def _unit(vectors: np.ndarray) -> np.ndarray:
    return vectors / np.linalg.norm(vectors, axis=-1, keepdims=True)


def gripper_from_hand(
    wrist_m: np.ndarray, thumb_m: np.ndarray, index_m: np.ndarray, geometry: HandGeometry
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Tool point, approach axis, closing axis and opening from the three marker centres
    ([F, 3] each)."""
    closing = _unit(index_m - thumb_m)
    middle = (thumb_m + index_m) / 2
    to_wrist = wrist_m - middle
    to_wrist = _unit(to_wrist - np.sum(to_wrist * closing, axis=1, keepdims=True) * closing)
    x_wrist, z_wrist = geometry.wrist_marker_m
    angle = np.arctan2(z_wrist - geometry.tip_marker_up_m, x_wrist)
    # to_wrist = cos(angle) x + sin(angle) z, and closing x to_wrist = -cos(angle) z + sin x
    forward = np.cos(angle) * to_wrist + np.sin(angle) * np.cross(closing, to_wrist)
    up = np.cross(forward, closing)
    tool = middle - geometry.tip_marker_up_m * up
    approach = _unit(tool - wrist_m)
    spread = np.linalg.norm(index_m - thumb_m, axis=1)
    opening = spread - 2 * (geometry.tip_marker_out_m + geometry.finger_radius_m)
    return tool, approach, closing, opening


def missing_hand_markers(names: Iterable[str]) -> list[str]:
    """The hand markers that following the hand needs and `names` (a scene's [hand] markers)
    lack."""
    given = set(names)
    return [name for name in HAND_MARKERS if name not in given]


def hand_marker_positions(markers: MarkerPath) -> tuple[np.ndarray, np.ndarray]:
    """Positions [3, F, 3] of the wrist, thumb and index markers of a reconstructed recording
    and where each is known [3, F] (triangulated, or placed by a pose)."""
    missing = [name for name in HAND_MARKERS if name not in markers.marker_names]
    if missing:
        raise ValueError(f"the recording has no hand markers {missing} (scene.toml [hand])")
    columns = [markers.marker_names.index(name) for name in HAND_MARKERS]
    known = (markers.valid[:, columns] | markers.estimated[:, columns]).T
    return markers.positions_m[:, columns].transpose(1, 0, 2), known


def gripper_path(
    markers: MarkerPath, geometry: HandGeometry, max_gap_frames: int = 5
) -> GripperPath:
    """The gripper-equivalent of every frame of a reconstructed recording."""
    positions, known = hand_marker_positions(markers)
    wrist, thumb, index = (
        filled_positions(path, seen, max_gap_frames, bridge="linear")
        for path, seen in zip(positions, known, strict=True)
    )
    with np.errstate(invalid="ignore"):
        tool, approach, closing, opening = gripper_from_hand(wrist, thumb, index, geometry)
    valid = np.all(np.isfinite(tool), axis=1)
    return GripperPath(
        markers.frames, tool, approach, closing, opening, valid, valid & ~np.all(known, axis=0)
    )
