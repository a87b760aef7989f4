"""What a real lab camera adds to a rendered frame: the pixel -> world map, uneven lighting, sensor noise.

All arrays are image-shaped (height, width) with pixel (u, v) = (column, row); world coordinates are
REP-103 metres on a horizontal plane.
"""
from __future__ import annotations

import cv2
import numpy as np

from flocking_core.vision.camera import UNDISTORT_CRITERIA, CameraModel, apply_homography
from flocking_core.world.layout import World

MAP_STEP = 4  # the pixel -> world map is computed every MAP_STEP pixels and interpolated (smooth; error << 1 mm)


def plane_map(camera: CameraModel, z: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the world x and y (float32 (H, W), m) seen at each image pixel on the plane at height ``z`` m."""
    cw, ch = -(-camera.width // MAP_STEP), -(-camera.height // MAP_STEP)
    # sample where cv2.resize (INTER_LINEAR) takes its source pixels, so the up-sampling is plain bilinear
    u = (np.arange(cw) + 0.5) * camera.width / cw - 0.5
    v = (np.arange(ch) + 0.5) * camera.height / ch - 0.5
    uu, vv = np.meshgrid(u, v)
    pts = np.stack([uu, vv], axis=-1).reshape(-1, 1, 2)
    und = np.asarray(cv2.undistortPoints(pts, camera.K, camera.dist, P=camera.K, criteria=UNDISTORT_CRITERIA))
    xy = apply_homography(np.linalg.inv(camera.plane_homography(z)), und.reshape(-1, 2)).reshape(ch, cw, 2)
    size = (camera.width, camera.height)
    x = cv2.resize(xy[..., 0].astype(np.float32), size, interpolation=cv2.INTER_LINEAR)
    y = cv2.resize(xy[..., 1].astype(np.float32), size, interpolation=cv2.INTER_LINEAR)
    return x, y


def floor_levels(world: World, x: np.ndarray, y: np.ndarray, floor: float, outside: float,
                 obstacle: float) -> np.ndarray:
    """Return the unlit grey level (float32 (H, W)) of the floor: arena, outside and obstacles (cylinders, walls)."""
    side = world.arena_side
    inside = (x >= 0) & (x <= side) & (y >= 0) & (y <= side)
    levels = np.where(inside, np.float32(floor), np.float32(outside)).astype(np.float32)
    for cx, cy, r in np.asarray(world.cylinders).reshape(-1, 3):
        levels[(x - cx) ** 2 + (y - cy) ** 2 <= r * r] = obstacle
    for x1, y1, x2, y2, half in np.asarray(world.segments).reshape(-1, 5):
        dx, dy = x2 - x1, y2 - y1
        t = np.clip(((x - x1) * dx + (y - y1) * dy) / max(dx * dx + dy * dy, 1e-12), 0.0, 1.0)
        levels[(x - x1 - t * dx) ** 2 + (y - y1 - t * dy) ** 2 <= half * half] = obstacle
    return levels


def lighting_gain(width: int, height: int, strength: float) -> np.ndarray:
    """Return the illumination gain (float32 (H, W), at most 1): a left-right gradient and a vignette.

    ``strength`` in [0, 1): the gain falls by ``strength`` across the image and by ``strength / 2``
    towards the corners.
    """
    u = np.linspace(0.0, 1.0, width, dtype=np.float32)
    v = np.linspace(-1.0, 1.0, height, dtype=np.float32)
    r2 = ((2.0 * u - 1.0)[None, :] ** 2 + v[:, None] ** 2) / 2.0
    return ((1.0 - strength * u)[None, :] * (1.0 - 0.5 * strength * r2)).astype(np.float32)


class NoiseBank:
    """Gaussian sensor noise (grey levels), precomputed once; a frame takes a row-shifted window of it.

    The noise is kept as its positive and negative parts (uint8) so that adding it to a frame is two
    saturating OpenCV operations.
    """

    def __init__(self, width: int, height: int, sigma: float, seed: int, spare_rows: int = 64) -> None:
        """Draw the noise for (height + spare_rows) rows of ``width`` BGR pixels with ``sigma`` grey levels."""
        rng = np.random.default_rng([seed, 0x5E4503])
        noise = rng.standard_normal((height + spare_rows, width, 3), dtype=np.float32) * np.float32(sigma)
        noise = np.rint(noise)
        self.positive = np.clip(noise, 0, 255).astype(np.uint8)
        self.negative = np.clip(-noise, 0, 255).astype(np.uint8)
        self.height = height
        self.spare_rows = spare_rows
        self.seed = seed

    def apply(self, image: np.ndarray, frame: int) -> None:
        """Add this frame's noise to ``image`` (uint8 (H, W, 3)) in place."""
        offset = (frame * 7919 + self.seed * 31) % (self.spare_rows + 1)
        rows = slice(offset, offset + self.height)
        cv2.add(image, self.positive[rows], dst=image)
        cv2.subtract(image, self.negative[rows], dst=image)


def rect_polygon(camera: CameraModel, rect: tuple[float, float, float, float], z: float,
                 per_edge: int = 12) -> np.ndarray:
    """Return the image polygon (int32 (M, 2) px) of a world rectangle (x_min, y_min, x_max, y_max) at height z."""
    x0, y0, x1, y1 = rect
    t = np.linspace(0.0, 1.0, per_edge, endpoint=False)
    edges = [np.column_stack([x0 + (x1 - x0) * t, np.full_like(t, y0)]),
             np.column_stack([np.full_like(t, x1), y0 + (y1 - y0) * t]),
             np.column_stack([x1 - (x1 - x0) * t, np.full_like(t, y1)]),
             np.column_stack([np.full_like(t, x0), y1 - (y1 - y0) * t])]
    xy = np.vstack(edges)
    uv = camera.project(np.column_stack([xy, np.full(len(xy), z)]))
    return np.rint(uv).astype(np.int32)
