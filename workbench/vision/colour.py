"""A camera's colour model: the diagonal white balance that maps the scene's known marker
colours to the colours the camera records, fitted from the blobs of its first frames.

A camera multiplies each channel by its own gain (its white balance) and the whole pixel by the
light's brightness, which varies across the image and over time. Brightness leaves a pixel's
hue and saturation as they are, so colours are matched on those (`workbench.vision.blobs`); the
gains do not, so they are estimated per camera and undone (`WhiteBalance.corrected`) before the
colours are matched against the scene's nominal ones. Green's gain is 1: a common gain is
brightness, which the match ignores.

The fit (`fit_white_balance`): the saturated blobs of a few frames, each by its mean colour,
are compared with the known colours by chromaticity (r, g, b over their sum). A blob belongs to
a colour when it lies near that colour's hue line, the chromaticities from white through it
(shading and the white light a marker reflects move its colour along that line), once the gains
are undone. In each frame each known colour takes its nearest blob, so that blobs of colours
the scene does not list count only where they lie nearest one. A grid search over the two log
gains for the least gated cost gives the start; assignment and a least-squares fit of the gains
(with a weak prior towards 1: a single known colour, such as the calibration marker's, fixes
only what it can) then alternate until the assignment no longer changes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np
from scipy.optimize import least_squares

from workbench.vision.blobs import ColourMatch, find_blobs, hsv_from_rgb

RGB = tuple[int, int, int]
GATE = 0.06  # largest chromaticity distance of a blob from its known colour's hue line
CHROMATICITY_SIGMA = 0.02  # spread of a blob's mean chromaticity about its colour's
PRIOR_SIGMA = 0.5  # the prior's spread on a log gain (a factor of 1.6)
START_GRID = (0.5, 21)  # log gains searched for a start: within this, in so many steps
MAX_ROUNDS = 10  # assignment and fit rounds at most
CANDIDATE_SATURATION = 0.6  # saturation floor of a candidate blob's pixels
CANDIDATE_ROUNDS = 4  # candidate searches at most, each in the frames corrected by the last fit
CANDIDATE_VALUE = 0.2  # brightness floor of a candidate blob's pixels
KEPT_COST_RATIO = 0.9  # a fit is kept when its cost is below this share of neutral gains' cost


@dataclass(frozen=True)
class WhiteBalance:
    """A camera's per-channel gains (red, green, blue; green 1) relative to the scene's
    nominal colours: the camera records a nominal colour c as about gains * c."""

    gains: tuple[float, float, float] = (1.0, 1.0, 1.0)

    @property
    def is_neutral(self) -> bool:
        """True when every gain is 1."""
        return self.gains == (1.0, 1.0, 1.0)

    @cached_property
    def _table(self) -> np.ndarray:
        """Lookup table (1, 256, 3; uint8) dividing each channel by its gain."""
        levels = np.arange(256, dtype=float)[:, None] / np.array(self.gains)[None, :]
        return np.clip(np.round(levels), 0, 255).astype(np.uint8)[None]

    def corrected(self, image: np.ndarray) -> np.ndarray:
        """An RGB image (uint8) with the gains undone: its colours as nominal ones."""
        return image if self.is_neutral else cv2.LUT(image, self._table)


def chromaticity(rgb: np.ndarray) -> np.ndarray:
    """Colours [N, 3] as chromaticities [N, 3] (each channel over the sum)."""
    rgb = np.asarray(rgb, float)
    return rgb / np.maximum(rgb.sum(axis=-1, keepdims=True), 1e-9)


def candidate_blobs(image: np.ndarray, min_area_px: int) -> np.ndarray:
    """The mean colours [N, 3] of the saturated blobs of an RGB image (`min_area_px` or more:
    8-connected regions of pixels above the candidate floors)."""
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV_FULL)
    floors = (0, round(CANDIDATE_SATURATION * 255), round(CANDIDATE_VALUE * 255))
    mask = cv2.inRange(hsv, floors, (255, 255, 255))
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    colours = [
        image[top : top + height, left : left + width][
            labels[top : top + height, left : left + width] == label
        ].mean(axis=0)
        for label, (left, top, width, height, area) in enumerate(stats[1:], start=1)
        if area >= min_area_px
    ]
    return np.array(colours).reshape(-1, 3)


def fit_white_balance(
    observed_rgb: np.ndarray, frame_of_blob: np.ndarray, known_rgb: Sequence[RGB]
) -> WhiteBalance:
    """The gains that map the known colours to the observed blobs' (mean colours [N, 3], the
    frame each is in [N]): a grid search for a start, then assignment and least squares
    alternated (module docstring). Neutral when no blob is near any known colour."""
    known = np.asarray(known_rgb, float)
    if len(observed_rgb) == 0:
        return WhiteBalance()
    fit = _Fit(observed_rgb, frame_of_blob, known)
    log_gains = fit.best_start()  # red, blue
    pairs = None
    for _ in range(MAX_ROUNDS):
        chosen = fit.pairs(log_gains)
        if len(chosen) == 0:
            return WhiteBalance()
        if pairs is not None and np.array_equal(chosen, pairs):
            break
        pairs = chosen
        log_gains = fit.refit(pairs)
    red, blue = np.exp(log_gains)
    return WhiteBalance((float(red), 1.0, float(blue)))


def _gains(log_gains: np.ndarray) -> np.ndarray:
    return np.exp([log_gains[0], 0.0, log_gains[1]])


class _Fit:
    """The blobs of some frames and the known colours, scored for candidate gains: in each
    frame, each known colour takes its nearest blob (a marker shows once in a frame; blobs of
    colours the scene does not list, such as the robot's hand marker, take part only where
    they lie nearest a known colour)."""

    def __init__(self, observed: np.ndarray, frames: np.ndarray, known: np.ndarray) -> None:
        order = np.argsort(frames, kind="stable")
        self.observed, self.known = observed[order], known
        frames = frames[order]
        self.starts = np.flatnonzero(np.r_[True, frames[1:] != frames[:-1]])  # of each frame's

    def distances(self, log_gains: np.ndarray) -> np.ndarray:
        """[N, K]: each blob's distance from each known colour's hue line."""
        return np.sqrt(_squared_hue_distances(self.observed, self.known, log_gains[None])[0])

    def pairs(self, log_gains: np.ndarray) -> np.ndarray:
        """[P, 2] (blob, known colour): each frame's nearest blob of each known colour, where
        within `GATE`."""
        distances, found = self.distances(log_gains), []
        for start, stop in zip(self.starts, [*self.starts[1:], len(distances)], strict=True):
            nearest = start + distances[start:stop].argmin(axis=0)
            for colour, blob in enumerate(nearest.tolist()):
                if distances[blob, colour] <= GATE:
                    found.append((blob, colour))
        return np.array(found, int).reshape(-1, 2)

    def cost(self, log_gains: np.ndarray) -> float:
        """Each frame's nearest blob of each known colour: squared distance, capped at the
        gate's (a colour out of view costs the cap at any gains)."""
        return float(self.costs(log_gains[None])[0])

    def costs(self, log_gains: np.ndarray) -> np.ndarray:
        """`cost` of each of the log gains [S, 2], as [S]."""
        squared = _squared_hue_distances(self.observed, self.known, log_gains)
        nearest = np.minimum.reduceat(np.minimum(squared, GATE**2), self.starts, axis=1)
        return nearest.sum(axis=(1, 2))

    def best_start(self) -> np.ndarray:
        """The log gains on a grid (`START_GRID`) of the least cost: a start from neutral gains
        would assign the blobs of a strong cast to the wrong colours."""
        steps = np.linspace(-START_GRID[0], START_GRID[0], START_GRID[1])
        starts = np.stack(np.meshgrid(steps, steps), axis=-1).reshape(-1, 2)
        costs = np.concatenate([self.costs(row) for row in np.split(starts, START_GRID[1])])
        return starts[int(np.argmin(costs))]

    def refit(self, pairs: np.ndarray) -> np.ndarray:
        """Log gains (red, blue) minimising the paired blobs' distances from their colours'
        hue lines, with the prior towards 1."""
        observed, known = self.observed[pairs[:, 0]], self.known[pairs[:, 1]]
        rows = np.arange(len(pairs))

        def residuals(log_gains: np.ndarray) -> np.ndarray:
            off = _off_hue(observed, known, log_gains)[rows, rows] / CHROMATICITY_SIGMA
            return np.concatenate([off.ravel(), log_gains / PRIOR_SIGMA])

        return least_squares(residuals, np.zeros(2)).x


def _squared_hue_distances(
    observed: np.ndarray, known: np.ndarray, log_gains: np.ndarray
) -> np.ndarray:
    """[S, N, K]: `_off_hue`'s squared lengths for each of the log gains [S, 2], without its
    vectors: a point's squared distance from white less the square of its part along the
    line, where that part is positive."""
    gains = np.exp(np.stack([log_gains[:, 0], np.zeros(len(log_gains)), log_gains[:, 1]], 1))
    points = chromaticity(observed[None] / gains[:, None]) - 1.0 / 3.0  # [S, N, 3]
    lines = _unit_hue_lines(known)
    along = np.maximum(points @ lines.T, 0.0)  # [S, N, K]
    return np.maximum(np.sum(points**2, axis=2, keepdims=True) - along**2, 0.0)


def _unit_hue_lines(known: np.ndarray) -> np.ndarray:
    """[K, 3]: the direction of each known colour's chromaticity from white."""
    lines = chromaticity(known) - 1.0 / 3.0
    return lines / np.linalg.norm(lines, axis=1, keepdims=True)


def _off_hue(observed: np.ndarray, known: np.ndarray, log_gains: np.ndarray) -> np.ndarray:
    """[N, K, 3]: each blob's chromaticity, gains undone, off each known colour's hue line
    (the chromaticities from white through the colour, which mixing it with white light and
    brightening it keep it on); a blob on the white side of the line is as far as white."""
    points = chromaticity(observed / _gains(log_gains)) - 1.0 / 3.0
    lines = _unit_hue_lines(known)
    along = np.maximum(points @ lines.T, 0.0)
    return points[:, None] - along[..., None] * lines[None]


def detections(
    frames: Sequence[np.ndarray],
    matches: Sequence[ColourMatch],
    balance: WhiteBalance,
    min_area_px: int,
) -> int:
    """How many (frame, colour) pairs have a blob of the colour in the frame corrected by
    `balance`."""
    found = 0
    for frame in frames:
        hsv = hsv_from_rgb(balance.corrected(frame))
        found += sum(bool(find_blobs(hsv, match, min_area_px)) for match in matches)
    return found


def white_balance_of_frames(
    frames: Sequence[np.ndarray],
    known_rgb: Sequence[RGB],
    min_area_px: int,
    neutral_tolerance: float = 0.0,
    matches: Sequence[ColourMatch] = (),
) -> WhiteBalance:
    """A camera's white balance fitted from the saturated blobs of `frames` (RGB, uint8);
    neutral when every gain is within `neutral_tolerance` of 1 (the fit's bias on an evenly
    balanced camera, whose rendered colours are not quite the nominal ones), or when the fit
    does not explain the frames' blobs clearly better than neutral gains: its gated cost not
    below `KEPT_COST_RATIO` of theirs (two gains are kept only for what they buy, as a lens
    model is; on an evenly balanced camera the fit lowers the cost by 1-5 %, on a cast one by
    a quarter or more, matching half as many markers again). Given the colour tests the
    caller detects its markers with (`matches`), a fit is kept only when it finds more of them
    in the frames than neutral gains do (on a random demonstration's neutral camera a fit of
    0.85 and 0.86 lowered the cost by more than a tenth and lost markers all the same).

    The blobs are found again in the frames corrected by each fit (a strong cast can lift the
    table or the carton over the saturation floor, and their regions swallow the markers), up
    to `CANDIDATE_ROUNDS` times or until the fit stays as it is; a fit within the neutral
    tolerance ends the search (its corrections are the tolerance's bias)."""
    balance, uncorrected = WhiteBalance(), None
    for _ in range(CANDIDATE_ROUNDS):
        found = [candidate_blobs(balance.corrected(frame), min_area_px) for frame in frames]
        colours = np.concatenate(found) * np.array(balance.gains)
        frame_of_blob = np.concatenate([np.full(len(blobs), i) for i, blobs in enumerate(found)])
        if uncorrected is None:  # the blobs as the camera records them: neutral's score
            uncorrected = _Fit(colours, frame_of_blob, np.asarray(known_rgb, float))
        fitted = fit_white_balance(colours, frame_of_blob, known_rgb)
        if all(abs(gain - 1.0) <= neutral_tolerance for gain in fitted.gains):
            return WhiteBalance()
        if np.allclose(fitted.gains, balance.gains, rtol=1e-3):
            break
        balance = fitted
    log_gains = np.log([fitted.gains[0], fitted.gains[2]])
    if uncorrected.cost(log_gains) >= KEPT_COST_RATIO * uncorrected.cost(np.zeros(2)):
        return WhiteBalance()
    if matches and detections(frames, matches, fitted, min_area_px) <= detections(
        frames, matches, WhiteBalance(), min_area_px
    ):
        return WhiteBalance()
    return fitted
