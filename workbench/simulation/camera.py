"""Pinhole cameras rendered by PyBullet's CPU renderer, and the pixel convention of its images.

Pixel convention (measured, see tests/test_sim_camera.py and docs/simulation.md): origin at the
top-left of the image, u to the right, v down, pixel centres at integer coordinates (the pixel in
column c, row r covers [c - 0.5, c + 0.5] x [r - 0.5, r + 0.5]). With OpenGL normalised device
coordinates (x_ndc, y_ndc) the renderer puts a point at

    u = W (x_ndc + 1) / 2,        v = H (1 - y_ndc) / 2 - 1,

that is one pixel higher than the naive `v = H (1 - y_ndc) / 2`.

A camera with lens distortion is rendered as a wider pinhole view of the same focal length
and remapped (`cv2.remap`) so that each output pixel shows the point a Brown-Conrady lens
(OpenCV's k1, k2, p1, p2, k3 on normalised coordinates) puts there: its `lens_camera()` is the
true model (K, distortion, pose) of the frames; `P_world()` is its pinhole part.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np
import pybullet as p

from workbench.simulation.recipe import (
    IDEAL_SENSOR,
    NO_DISTORTION,
    CameraSpec,
    LightingSpec,
    SensorSpec,
    VideoSpec,
)
from workbench.vision.lens import LensCamera

NEAR_M = 0.05
FAR_M = 10.0
PIXEL_CONVENTION = (
    "origin top-left of the image, u to the right (columns), v down (rows); pixel centres at "
    "integer coordinates: the pixel in column c, row r covers [c-0.5, c+0.5] x [r-0.5, r+0.5]; "
    "[u, v, 1] ~ P @ [x, y, z, 1]"
)


@dataclass(frozen=True)
class Camera:
    """A camera pose and intrinsics: eye, target, up in the world frame (m), vertical fov (deg)."""

    name: str
    eye_m: tuple[float, float, float]
    target_m: tuple[float, float, float]
    up: tuple[float, float, float]
    fov_deg: float
    width_px: int
    height_px: int
    distortion: tuple[float, ...] = NO_DISTORTION
    sensor: SensorSpec = IDEAL_SENSOR

    @classmethod
    def from_spec(cls, spec: CameraSpec, video: VideoSpec) -> Camera:
        """The camera a recipe describes, at the recipe's image size."""
        return cls(
            spec.name,
            spec.eye_m,
            spec.target_m,
            spec.up,
            spec.fov_deg,
            video.width_px,
            video.height_px,
            spec.distortion,
            spec.sensor,
        )

    def view_matrix(self) -> np.ndarray:
        """4x4 OpenGL view matrix (world to camera), row-major numpy."""
        flat = p.computeViewMatrix(list(self.eye_m), list(self.target_m), list(self.up))
        return np.array(flat).reshape(4, 4).T

    def projection_matrix(self) -> np.ndarray:
        """4x4 OpenGL projection matrix (camera to clip), row-major numpy."""
        aspect = self.width_px / self.height_px
        flat = p.computeProjectionMatrixFOV(self.fov_deg, aspect, NEAR_M, FAR_M)
        return np.array(flat).reshape(4, 4).T

    def P_world(self, naive: bool = False) -> np.ndarray:
        """3x4 projection matrix from world points to pixels in the renderer's convention.

        `naive=True` gives the textbook mapping (v = H (1 - y_ndc) / 2) the images do not follow.
        """
        w, h = self.width_px, self.height_px
        v_shift = h / 2 if naive else h / 2 - 1
        pixels_from_clip = np.array([[w / 2, 0, 0, w / 2], [0, -h / 2, 0, v_shift], [0, 0, 0, 1]])
        P = pixels_from_clip @ self.projection_matrix() @ self.view_matrix()
        return P / np.linalg.norm(P[2, :3])

    def focal_px(self) -> float:
        """Focal length in pixels (square pixels)."""
        return self.height_px / 2 / np.tan(np.radians(self.fov_deg) / 2)

    def matrix(self) -> np.ndarray:
        """Intrinsic matrix K [3, 3] in the renderer's pixel convention."""
        f = self.focal_px()
        return np.array([[f, 0, self.width_px / 2], [0, f, self.height_px / 2 - 1], [0, 0, 1]])

    def lens_camera(self) -> LensCamera:
        """The true OpenCV-style model of the frames: K, distortion, world-to-camera pose."""
        view = np.diag([1.0, -1.0, -1.0]) @ self.view_matrix()[:3]
        return LensCamera(
            self.matrix(),
            np.array(self.distortion, float),
            (self.width_px, self.height_px),
            view[:, :3],
            view[:, 3],
        )

    def pixels_from_points(self, points_m: np.ndarray) -> np.ndarray:
        """True pixels [N, 2] of world points [N, 3], lens distortion included."""
        if not any(self.distortion):
            return pixels_from_points(self.P_world(), points_m)
        return self.lens_camera().pixels_from_points(points_m)

    def wide(self) -> Camera:
        """The pinhole camera rendered before distorting: the same focal length, an image
        wide enough for every output pixel (itself without distortion)."""
        if not any(self.distortion):
            return self
        corners = _border_pixels(self.width_px, self.height_px)
        rays = self.lens_camera().undistorted_rays(corners)
        f = self.focal_px()
        half_w = math.ceil(f * np.abs(rays[:, 0]).max()) + 2
        half_h = math.ceil(f * np.abs(rays[:, 1]).max()) + 3
        width = self.width_px + 2 * max(0, half_w - self.width_px // 2)
        height = self.height_px + 2 * max(0, half_h - self.height_px // 2)
        fov = np.degrees(2 * np.arctan(height / 2 / f))
        return dataclasses.replace(
            self, fov_deg=float(fov), width_px=width, height_px=height, distortion=NO_DISTORTION
        )


def _border_pixels(width: int, height: int) -> np.ndarray:
    """The pixels [N, 2] along the image's border (u, v)."""
    u, v = np.arange(width, dtype=float), np.arange(height, dtype=float)
    return np.concatenate(
        [
            np.c_[u, np.zeros(width)],
            np.c_[u, np.full(width, height - 1.0)],
            np.c_[np.zeros(height), v],
            np.c_[np.full(height, width - 1.0), v],
        ]
    )


@functools.cache
def distortion_maps(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """For each output pixel of a distorting camera, where it lies in `camera.wide()`'s
    image: maps (x, y) [H, W] float32 for `cv2.remap`."""
    wide = camera.wide()
    u, v = np.meshgrid(np.arange(camera.width_px), np.arange(camera.height_px))
    rays = camera.lens_camera().undistorted_rays(np.c_[u.ravel(), v.ravel()].astype(float))
    pixels = rays @ wide.matrix()[:2, :2].T + wide.matrix()[:2, 2]
    shape = (camera.height_px, camera.width_px)
    return (
        pixels[:, 0].reshape(shape).astype(np.float32),
        pixels[:, 1].reshape(shape).astype(np.float32),
    )


def distort(image: np.ndarray, camera: Camera, nearest: bool = False) -> np.ndarray:
    """An image of `camera.wide()` as `camera`'s distorting lens shows it (unchanged without
    distortion); `nearest` for labels (segmentation), bilinear otherwise."""
    if not any(camera.distortion):
        return image
    map_x, map_y = distortion_maps(camera)
    interpolation = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return cv2.remap(image, map_x, map_y, interpolation, borderMode=cv2.BORDER_REPLICATE)


def sensor_gain(camera: Camera, time_s: float) -> np.ndarray | None:
    """The gain [H, W, 3] on a frame at `time_s`: brightness gradient, flicker and white
    balance of the camera's sensor (None when all are neutral)."""
    sensor = camera.sensor
    neutral = (
        not any(sensor.light_gradient)
        and sensor.light_flicker[0] == 0
        and sensor.white_balance == (1.0, 1.0, 1.0)
    )
    if neutral:
        return None
    w, h = camera.width_px, camera.height_px
    x = (np.arange(w) - (w - 1) / 2) / ((w - 1) / 2)
    y = (np.arange(h) - (h - 1) / 2) / ((h - 1) / 2)
    gx, gy = sensor.light_gradient
    amplitude, period_s = sensor.light_flicker
    spatial = 1 + gx * x[None, :] + gy * y[:, None]
    temporal = 1 + amplitude * math.sin(2 * math.pi * time_s / period_s)
    return (spatial * temporal)[:, :, None] * np.array(sensor.white_balance)[None, None, :]


def expose(
    frames: list[np.ndarray],
    camera: Camera,
    time_s: float,
    sigma_grey: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """The recorded frame from renders of the wide view over the exposure: their mean,
    distorted, the sensor's gains applied, noise added (the bare render when all are off)."""
    gain = sensor_gain(camera, time_s)
    if len(frames) == 1 and gain is None:
        return add_noise(distort(frames[0], camera), sigma_grey, rng)
    mean = np.mean(np.stack(frames).astype(np.float32), axis=0)
    image = distort(mean, camera)
    if gain is not None:
        image = image * gain.astype(np.float32)
    image = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    return add_noise(image, sigma_grey, rng)


def pixels_from_points(P: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """Project (N, 3) points through a 3x4 matrix: (N, 2) pixels (u, v)."""
    points_m = np.atleast_2d(points_m)
    homogeneous = np.c_[points_m, np.ones(len(points_m))] @ P.T
    return homogeneous[:, :2] / homogeneous[:, 2:3]


def depths_from_points(P: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """Distance of (N, 3) points in front of the camera along its axis (m), P normalised."""
    points_m = np.atleast_2d(points_m)
    return np.c_[points_m, np.ones(len(points_m))] @ P[2]


def render(camera: Camera, lighting: LightingSpec, client: int) -> tuple[np.ndarray, np.ndarray]:
    """Render one noiseless frame: (H, W, 3) uint8 RGB and (H, W) int segmentation (body ids)."""
    _, _, rgba, _, segmentation = p.getCameraImage(
        camera.width_px,
        camera.height_px,
        camera.view_matrix().T.ravel().tolist(),
        camera.projection_matrix().T.ravel().tolist(),
        lightDirection=list(lighting.direction),
        lightAmbientCoeff=lighting.ambient,
        lightDiffuseCoeff=lighting.diffuse,
        lightSpecularCoeff=lighting.specular,
        shadow=int(lighting.shadow),
        renderer=p.ER_TINY_RENDERER,
        physicsClientId=client,
    )
    shape = (camera.height_px, camera.width_px)
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(*shape, 4)[:, :, :3]
    return rgb, np.asarray(segmentation, dtype=np.int64).reshape(shape)


def add_noise(rgb: np.ndarray, sigma_grey: float, rng: np.random.Generator) -> np.ndarray:
    """Add Gaussian image noise of `sigma_grey` grey levels, clipped to uint8."""
    if sigma_grey <= 0:
        return rgb
    noisy = rgb.astype(np.float32) + rng.normal(0.0, sigma_grey, rgb.shape).astype(np.float32)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
