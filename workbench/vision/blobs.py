"""Colour-blob detection: find markers of a known colour in an RGB image, sub-pixel.

Shared by the tracker (windows around predictions) and the calibrator (the robot's hand
marker at rest frames). Colours are matched in HSV: hue within a tolerance of the marker's
hue, saturation and value above floors, so shading changes brightness but not identity.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import NamedTuple

import cv2
import numpy as np

from workbench.framework.stages import parameters_of, setting

HUE_LEVELS = 256  # hue steps of an HSV_FULL image
CENTRE_HUE = 128  # windows searched together have their hues turned to put the marker's here


@dataclass(frozen=True)
class ColourMatch:
    """Which pixels count as a marker's colour (hue in degrees 0-360, others 0-1)."""

    hue_deg: float
    hue_tolerance_deg: float = setting(
        14.0, "deg", "largest hue difference of a marker pixel from the marker's colour", above=0
    )
    min_saturation: float = setting(
        0.6,
        "",
        "saturation floor of marker pixels (0-1); the carton and skin stay below it",
        low=0,
        high=1,
    )
    min_value: float = setting(0.2, "", "brightness floor of marker pixels (0-1)", low=0, high=1)

    @classmethod
    def from_rgb(cls, rgb: tuple[int, int, int], **tolerances: float) -> ColourMatch:
        """The match for a nominal RGB colour (0-255)."""
        pixel = np.array([[rgb]], dtype=np.uint8)
        hue = float(cv2.cvtColor(pixel, cv2.COLOR_RGB2HSV_FULL)[0, 0, 0]) * 360.0 / HUE_LEVELS
        return cls(hue, **tolerances)

    @property
    def hue_level(self) -> int:
        """The marker's hue in HSV_FULL steps (0-255)."""
        return round(self.hue_deg * HUE_LEVELS / 360.0) % HUE_LEVELS

    @cached_property
    def centred(self) -> ColourMatch:
        """The same test for an image whose hues are turned by `hue_shift`."""
        return replace(self, hue_deg=CENTRE_HUE * 360.0 / HUE_LEVELS)

    @cached_property
    def hue_shift(self) -> int:
        """Hue steps (mod 256) that turn this marker's hue to `CENTRE_HUE`."""
        return (CENTRE_HUE - self.hue_level) % HUE_LEVELS

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        """Mask (uint8, 255 where matching) of an HSV_FULL image (uint8, hue 0-255)."""
        return _within(hsv, self._mask_ranges)

    @cached_property
    def _mask_ranges(self) -> list[HsvRange]:
        reach = int(self.hue_tolerance_deg * HUE_LEVELS / 360.0)
        return self._hue_ranges(
            reach, (round(self.min_saturation * 255), round(self.min_value * 255))
        )

    @cached_property
    def saturation_ramp(self) -> np.ndarray:
        """Lookup table (256, uint8) of saturation ramped from half to 1.5 times the floor."""
        ramp = (np.arange(256) / 255.0 - 0.5 * self.min_saturation) / self.min_saturation
        return np.round(255 * np.clip(ramp, 0.0, 1.0)).astype(np.uint8)

    def weights(self, hsv: np.ndarray) -> np.ndarray:
        """Soft membership (uint8, 0-255) of an HSV_FULL image: saturation ramped from half to
        1.5 times the floor, hue within twice the tolerance, value above its floor."""
        gate = _within(hsv, self._weight_ranges)
        return cv2.bitwise_and(cv2.LUT(cv2.extractChannel(hsv, 1), self.saturation_ramp), gate)

    @cached_property
    def _weight_ranges(self) -> list[HsvRange]:
        reach = int(2 * self.hue_tolerance_deg * HUE_LEVELS / 360.0)
        return self._hue_ranges(reach, (0, round(self.min_value * 255)))

    def _hue_ranges(self, reach: int, floors: tuple[int, int]) -> list[HsvRange]:
        """The HSV boxes of pixels within `reach` hue steps of the marker's (two where the
        hues wrap around), saturation and value at least `floors`."""
        low, high = self.hue_level - reach, self.hue_level + reach
        hues = [(max(low, 0), min(high, 255))]
        if low < 0:
            hues.append((low + HUE_LEVELS, 255))
        if high > 255:
            hues.append((0, high - HUE_LEVELS))
        return [((start, *floors), (stop, 255, 255)) for start, stop in hues]


HsvRange = tuple[tuple[int, int, int], tuple[int, int, int]]  # lowest and highest HSV


def _within(hsv: np.ndarray, ranges: Sequence[HsvRange]) -> np.ndarray:
    """Mask (uint8, 255 where matching) of the pixels inside any of the HSV boxes."""
    mask = cv2.inRange(hsv, *ranges[0])
    for lowest, highest in ranges[1:]:
        mask = cv2.bitwise_or(mask, cv2.inRange(hsv, lowest, highest))
    return mask


COLOUR_PARAMETERS = parameters_of(ColourMatch)
"""The colour-match parameters every stage that detects markers offers."""


class Blob(NamedTuple):
    """A connected region of matching pixels: centroid (px, image coordinates), area, and,
    where asked for, its mean hue's difference from the colour searched for (degrees; weighted
    as the centroid; NaN when not measured)."""

    u: float
    v: float
    area_px: int
    hue_offset_deg: float = math.nan


class Tile(NamedTuple):
    """Columns `left`..`right`-1 and rows 0..`height`-1 of a mask: an image window whose
    top-left pixel is `origin` (u, v) in the image."""

    left: int
    right: int
    height: int
    origin: tuple[int, int]
    hued: bool = False  # its blobs' hue measured


Bounds = tuple[int, int, int, int]  # left, top, right, bottom (exclusive) of a window, px
Box = tuple[int, int, int, int]  # x, y, width, height of a contour's bounding box, px
Crop = tuple[slice, slice]  # rows, columns of a mask
Weights = Callable[[Crop], np.ndarray]  # soft membership of a crop of a mask


class Measures(NamedTuple):
    """What measures the blobs of a mask, each a function of a crop of it: the colour's soft
    membership, the same over the mask grown by one pixel, and the hues (HSV_FULL steps)
    turned to put the colour's at `CENTRE_HUE` (for the tiles whose blobs' hue is measured)."""

    weights: Weights
    grown: Weights
    hues: Weights | None


GROW = np.ones((3, 3), np.uint8)  # a blob's region grown by one pixel for its centroid
THIN_HOLE_PX = 4  # a hole whose contour is this narrow is at most 2 px across: grown over


def hsv_from_rgb(image: np.ndarray) -> np.ndarray:
    """HSV with hue over the full 0-255 range (finer than OpenCV's 0-179)."""
    return cv2.cvtColor(image, cv2.COLOR_RGB2HSV_FULL)


def find_blobs(
    hsv: np.ndarray, colour: ColourMatch, min_area_px: int = 3, origin: tuple[int, int] = (0, 0)
) -> list[Blob]:
    """Blobs of `colour` in an HSV image (or a window of one whose top-left is `origin`),
    largest first; integer centroid coordinates are pixel centres.

    A blob is an 8-connected region of matching pixels (its area counts them), found by its
    outer contour (sequential, unlike OpenCV's threaded labelling, which costs more than it
    saves on small windows); its centroid is weighted by `ColourMatch.weights` over the
    region grown by one pixel, so that the edge pixels, part marker and part background,
    count by how much of the marker they hold.
    """
    mask = colour.mask(hsv)
    if cv2.countNonZero(mask) < min_area_px:
        return []

    def weights(crop: Crop) -> np.ndarray:
        return colour.weights(hsv[crop])

    def grown(crop: Crop) -> np.ndarray:
        return cv2.bitwise_and(weights(crop), cv2.dilate(mask[crop], GROW))

    tile = Tile(0, mask.shape[1], mask.shape[0], origin)
    return blobs_in_tiles(mask, [tile], Measures(weights, grown, None), min_area_px)[0]


class WindowSearch:
    """`find_blobs` in each window of an RGB image, each for its own colour, all at once.

    The windows are copied onto one canvas, side by side (`tiles_side_by_side`), and converted
    to HSV together; each window's hues are turned to put its colour's at `CENTRE_HUE`, so that
    one threshold, one soft membership and one contour search serve every window whose colours
    share tolerances. The canvases are kept from one call to the next.
    """

    def __init__(self) -> None:
        self._buffers: dict[str, np.ndarray] = {}

    def __call__(
        self,
        image: np.ndarray,
        windows: Sequence[tuple[Bounds, ColourMatch]],
        min_area_px: int,
        hued: Sequence[bool] = (),
    ) -> list[list[Blob]]:
        """Each window's blobs (bounds in the image, colour), largest first; the blobs of the
        windows `hued` marks have their hue measured."""
        found: list[list[Blob]] = [[] for _ in windows]
        groups: dict[ColourMatch, list[int]] = {}
        for index, ((left, top, right, bottom), colour) in enumerate(windows):
            if right > left and bottom > top:
                groups.setdefault(colour.centred, []).append(index)
        for centred, indices in groups.items():
            chosen = [windows[index] for index in indices]
            flags = [index < len(hued) and hued[index] for index in indices]
            searched = self._together(image, chosen, flags, centred, min_area_px)
            for index, blobs in zip(indices, searched, strict=True):
                found[index] = blobs
        return found

    def _together(
        self,
        image: np.ndarray,
        windows: Sequence[tuple[Bounds, ColourMatch]],
        hued: Sequence[bool],
        centred: ColourMatch,
        min_area_px: int,
    ) -> list[list[Blob]]:
        tiles = tiles_side_by_side(windows, hued)
        shape = (max(tile.height for tile in tiles), tiles[-1].right, 3)
        # one hue shift per column, added down the whole canvas: below and between the tiles
        # the canvas is black, whose value is under every floor, so no hue there matters
        canvas, shifts = self._buffer("canvas", shape), self._buffer("shifts", (1, *shape[1:]))
        canvas.fill(0)
        shifts.fill(0)
        for tile, ((left, top, right, bottom), colour) in zip(tiles, windows, strict=True):
            canvas[: tile.height, tile.left : tile.right] = image[top:bottom, left:right]
            shifts[0, tile.left : tile.right, 0] = colour.hue_shift
        hsv = cv2.cvtColor(canvas, cv2.COLOR_RGB2HSV_FULL, dst=self._buffer("hsv", shape))
        np.add(hsv, shifts, out=hsv)  # hues wrap around
        mask, weights = centred.mask(hsv), centred.weights(hsv)
        grown = cv2.bitwise_and(weights, cv2.dilate(mask, GROW))
        hue = hsv[..., 0]
        measures = Measures(weights.__getitem__, grown.__getitem__, hue.__getitem__)
        return blobs_in_tiles(mask, tiles, measures, min_area_px)

    def _buffer(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """A uint8 array of `shape` on the buffer `name`, grown when too small."""
        size = math.prod(shape)
        if name not in self._buffers or self._buffers[name].size < size:
            self._buffers[name] = np.empty(2 * size, np.uint8)
        return self._buffers[name][:size].reshape(shape)


def tiles_side_by_side(
    windows: Sequence[tuple[Bounds, ColourMatch]], hued: Sequence[bool]
) -> list[Tile]:
    """Places for the windows on one canvas: side by side from row 0, a column apart, so that
    no region touches another window's (and the canvas's rows are long: OpenCV filters and
    converts long rows faster than many short ones); `hued` marks the windows whose blobs' hue
    is measured."""
    tiles, start = [], 0
    for ((left, top, right, bottom), _), flag in zip(windows, hued, strict=True):
        tiles.append(Tile(start, start + right - left, bottom - top, (left, top), flag))
        start += right - left + 1
    return tiles


def blobs_in_tiles(
    mask: np.ndarray, tiles: Sequence[Tile], measures: Measures, min_area_px: int
) -> list[list[Blob]]:
    """The blobs of each tile of a mask (uint8, 255 where matching; tiles side by side, a
    column apart), largest first, measured by `measures`."""
    contours, hierarchy = cv2.findContours(mask, cv2.RETR_TREE, cv2.CHAIN_APPROX_SIMPLE)
    if hierarchy is None:
        return [[] for _ in tiles]
    outer: list[list[tuple[np.ndarray, Box]]] = [[] for _ in tiles]
    thick_holes = [False] * len(tiles)
    lefts = [tile.left for tile in tiles]
    for contour, parent in zip(contours, hierarchy[0, :, 3].tolist(), strict=True):
        box = cv2.boundingRect(contour)
        index = bisect.bisect_right(lefts, box[0]) - 1
        if parent < 0:
            outer[index].append((contour, box))
        elif min(box[2:]) > THIN_HOLE_PX:
            thick_holes[index] = True
    found = []
    for tile, regions, thick in zip(tiles, outer, thick_holes, strict=True):
        blobs = []
        for contour, box in regions:
            if box[2] * box[3] < min_area_px:
                continue  # fewer pixels than the smallest blob
            if not thick and (
                len(regions) == 1 or all(other is box or _apart(box, other) for _, other in regions)
            ):
                blob = _measure_alone(mask, measures, box, tile)
            else:
                blob = measure_blob(mask, measures, contour, box, tile)
            if blob.area_px >= min_area_px:
                blobs.append(blob)
        found.append(sorted(blobs, key=lambda b: -b.area_px) if len(blobs) > 1 else blobs)
    return found


def _crop(box: Box, tile: Tile) -> Crop:
    """A contour's bounding box grown by one pixel, within its tile."""
    x, y, w, h = box
    return slice(max(y - 1, 0), min(y + h + 1, tile.height)), slice(
        max(x - 1, tile.left), min(x + w + 1, tile.right)
    )


def measure_blob(
    mask: np.ndarray, measures: Measures, contour: np.ndarray, box: Box, tile: Tile
) -> Blob:
    """The blob inside an outer contour (bounding `box`) of `mask`: the matching pixels it
    encloses, and their centroid and hue weighted by the colour's soft membership over the
    region grown by one pixel."""
    rows, columns = crop = _crop(box, tile)
    region = np.zeros((rows.stop - rows.start, columns.stop - columns.start), np.uint8)
    offset = (-columns.start, -rows.start)
    cv2.drawContours(region, [contour], 0, 1, thickness=cv2.FILLED, offset=offset)
    area = cv2.countNonZero(cv2.bitwise_and(mask[crop], region))
    weighted = measures.weights(crop) * cv2.dilate(region, GROW)
    return _centroid(weighted, _hues(measures, crop, tile), crop, area, tile)


def _apart(box: Box, other: Box) -> bool:
    """True when no pixel of the region in `other` is within a pixel of the crop of `box`
    (`_crop`): it neither counts in that region's area nor grows into its weights."""
    x, y, w, h = box
    left, top, width, height = other
    return left + width <= x - 2 or left >= x + w + 2 or top + height <= y - 2 or top >= y + h + 2


def _measure_alone(mask: np.ndarray, measures: Measures, box: Box, tile: Tile) -> Blob:
    """`measure_blob` for a region apart from the tile's others, whose holes are all thin:
    every matching pixel of its crop is the region's, and growing the mask grows the region
    (holes filled)."""
    crop = _crop(box, tile)
    area = cv2.countNonZero(mask[crop])
    return _centroid(measures.grown(crop), _hues(measures, crop, tile), crop, area, tile)


def _hues(measures: Measures, crop: Crop, tile: Tile) -> np.ndarray | None:
    """The crop's hues where the tile's blobs have their hue measured, else None."""
    return measures.hues(crop) if tile.hued and measures.hues is not None else None


def _centroid(
    weighted: np.ndarray, hues: np.ndarray | None, crop: Crop, area: int, tile: Tile
) -> Blob:
    moments = cv2.moments(weighted)
    weight = moments["m00"]
    u = tile.origin[0] + (crop[1].start - tile.left) + moments["m10"] / weight
    v = tile.origin[1] + crop[0].start + moments["m01"] / weight
    if hues is None:
        return Blob(u, v, area)
    hue = float(np.vdot(weighted.astype(np.float32), hues)) / weight - CENTRE_HUE
    return Blob(u, v, area, hue * 360.0 / HUE_LEVELS)


def window_bounds(
    centre: tuple[float, float], radius_px: float, size_px: tuple[int, int]
) -> Bounds:
    """Integer bounds (left, top, right, bottom; right/bottom exclusive) of a square window
    around `centre`, clipped to an image of `size_px` (width, height)."""
    (u, v), (width, height) = centre, size_px
    return (
        _clipped(math.floor(u - radius_px), width),
        _clipped(math.floor(v - radius_px), height),
        _clipped(math.ceil(u + radius_px) + 1, width),
        _clipped(math.ceil(v + radius_px) + 1, height),
    )


def _clipped(value: int, high: int) -> int:
    """`value` within 0..`high`."""
    return 0 if value < 0 else high if value > high else value
