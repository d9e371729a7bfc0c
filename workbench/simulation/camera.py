"""Pinhole cameras rendered by PyBullet's CPU renderer, and the pixel convention of its images.

Pixel convention (measured, see tests/test_sim_camera.py and docs/simulation.md): origin at the
top-left of the image, u to the right, v down, pixel centres at integer coordinates (the pixel in
column c, row r covers [c - 0.5, c + 0.5] x [r - 0.5, r + 0.5]). With OpenGL normalised device
coordinates (x_ndc, y_ndc) the renderer puts a point at

    u = W (x_ndc + 1) / 2,        v = H (1 - y_ndc) / 2 - 1,

that is one pixel higher than the naive `v = H (1 - y_ndc) / 2`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from workbench.simulation.recipe import CameraSpec, LightingSpec, VideoSpec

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
