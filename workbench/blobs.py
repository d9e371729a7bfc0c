"""Colour-blob detection: find markers of a known colour in an RGB image, sub-pixel.

Shared by the tracker (windows around predictions) and the calibrator (the robot's hand
marker at rest frames). Colours are matched in HSV: hue within a tolerance of the marker's
hue, saturation and value above floors, so shading changes brightness but not identity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property

import cv2
import numpy as np

from workbench.stages import Parameter


@dataclass(frozen=True)
class ColourMatch:
    """Which pixels count as a marker's colour (hue in degrees 0-360, others 0-1)."""

    hue_deg: float
    hue_tolerance_deg: float = 14.0
    min_saturation: float = 0.6
    min_value: float = 0.2

    @classmethod
    def from_rgb(cls, rgb: tuple[int, int, int], **tolerances: float) -> ColourMatch:
        """The match for a nominal RGB colour (0-255)."""
        pixel = np.array([[rgb]], dtype=np.uint8)
        hue = float(cv2.cvtColor(pixel, cv2.COLOR_RGB2HSV_FULL)[0, 0, 0]) * 360.0 / 256.0
        return cls(hue, **tolerances)

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        """Mask (uint8, 255 where matching) of an HSV_FULL image (uint8, hue 0-255)."""
        centre = round(self.hue_deg * 256.0 / 360.0)
        tolerance = int(self.hue_tolerance_deg * 256.0 / 360.0)
        floors = (round(self.min_saturation * 255), round(self.min_value * 255))
        low, high = centre - tolerance, centre + tolerance
        ranges = [(max(low, 0), min(high, 255))]
        if low < 0:
            ranges.append((low + 256, 255))
        if high > 255:
            ranges.append((0, high - 256))
        mask = None
        for start, stop in ranges:
            part = cv2.inRange(hsv, (start, *floors), (stop, 255, 255))
            mask = part if mask is None else cv2.bitwise_or(mask, part)
        return mask

    @cached_property
    def weight_table(self) -> np.ndarray:
        """Per-channel lookup table (256 x 1 x 3, uint8) of the soft membership `weights`."""
        levels = np.arange(256)
        hue_offset = np.abs((levels * 360.0 / 256.0 - self.hue_deg + 180.0) % 360.0 - 180.0)
        hue = np.where(hue_offset <= 2 * self.hue_tolerance_deg, 255, 0)
        ramp = (levels / 255.0 - 0.5 * self.min_saturation) / self.min_saturation
        saturation = np.round(255 * np.clip(ramp, 0.0, 1.0))
        value = np.where(levels >= round(self.min_value * 255), 255, 0)
        return np.stack([hue, saturation, value], axis=-1).astype(np.uint8)[:, None, :]

    def weights(self, hsv: np.ndarray) -> np.ndarray:
        """Soft membership (uint8, 0-255) of an HSV_FULL image: saturation ramped from half to
        1.5 times the floor, hue within twice the tolerance, value above its floor."""
        return cv2.LUT(hsv, self.weight_table).min(axis=2)


COLOUR_PARAMETERS = tuple(
    Parameter(field.name, field.default, unit, description)
    for field, (unit, description) in zip(
        fields(ColourMatch)[1:],
        [
            ("deg", "largest hue difference of a marker pixel from the marker's colour"),
            ("", "saturation floor of marker pixels (0-1); the carton and skin stay below it"),
            ("", "brightness floor of marker pixels (0-1)"),
        ],
        strict=True,
    )
)
"""The colour-match parameters every stage that detects markers offers."""


@dataclass(frozen=True)
class Blob:
    """A connected region of matching pixels: centroid (px, image coordinates) and area."""

    u: float
    v: float
    area_px: int


GROW = np.ones((3, 3), np.uint8)  # a blob's region grown by one pixel for its centroid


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
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    blobs = [measure_blob(hsv, mask, colour, contour, origin) for contour in contours]
    return sorted(
        (blob for blob in blobs if blob.area_px >= min_area_px), key=lambda blob: -blob.area_px
    )


def measure_blob(
    hsv: np.ndarray,
    mask: np.ndarray,
    colour: ColourMatch,
    contour: np.ndarray,
    origin: tuple[int, int],
) -> Blob:
    """The blob inside an outer contour of `mask`: the matching pixels it encloses, and their
    centroid weighted by the colour's soft membership over the region grown by one pixel."""
    height, width = mask.shape
    x, y, w, h = cv2.boundingRect(contour)
    left, top = max(x - 1, 0), max(y - 1, 0)
    right, bottom = min(x + w + 1, width), min(y + h + 1, height)
    region = np.zeros((bottom - top, right - left), np.uint8)
    cv2.drawContours(region, [contour], 0, 1, thickness=cv2.FILLED, offset=(-left, -top))
    area = cv2.countNonZero(cv2.bitwise_and(mask[top:bottom, left:right], region))
    moments = cv2.moments(colour.weights(hsv[top:bottom, left:right]) * cv2.dilate(region, GROW))
    u = origin[0] + left + moments["m10"] / moments["m00"]
    return Blob(u, origin[1] + top + moments["m01"] / moments["m00"], area)


def window_bounds(
    centre: tuple[float, float], radius_px: float, size_px: tuple[int, int]
) -> tuple[int, int, int, int]:
    """Integer bounds (left, top, right, bottom; right/bottom exclusive) of a square window
    around `centre`, clipped to an image of `size_px` (width, height)."""
    width, height = size_px
    left = min(max(math.floor(centre[0] - radius_px), 0), width)
    top = min(max(math.floor(centre[1] - radius_px), 0), height)
    right = min(max(math.ceil(centre[0] + radius_px) + 1, 0), width)
    bottom = min(max(math.ceil(centre[1] + radius_px) + 1, 0), height)
    return left, top, right, bottom
