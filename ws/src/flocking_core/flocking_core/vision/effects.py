"""What a real lab adds to a rendered frame: the pixel -> world map, floor texture, light, blur, sensor, JPEG.

All arrays are image-shaped (height, width) with pixel (u, v) = (column, row); world coordinates are
REP-103 metres on a horizontal plane. Everything random is drawn from ``numpy.random.default_rng``
seeded with the render seed (and the frame index for what changes per frame): deterministic.
"""
from __future__ import annotations

import math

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


def floor_texture(x: np.ndarray, y: np.ndarray, tile_m: float, grout_level: float, tile_jitter: float,
                  scuffs: int, scuff_level: float, seed: int) -> np.ndarray:
    """Return the floor's texture (float32 (H, W)), a factor (about 1) on its unlit grey level.

    Square tiles of ``tile_m`` m (0: none) whose level varies by +-``tile_jitter`` (a fraction), with
    grout lines 6 mm wide ``grout_level`` (a fraction, + lighter) off; ``scuffs`` streaks and stains
    (0.02-0.3 m, lighter or darker by up to ``scuff_level``, a fraction), a few of them tape-bright
    and thin. World-fixed, so the floor does not change between frames.
    """
    texture = np.ones(x.shape, dtype=np.float32)
    rng = np.random.default_rng([seed, 0x71E5])
    if tile_m > 0.0:
        col, row = np.floor(x / tile_m), np.floor(y / tile_m)
        key = (col.astype(np.int64) * 7919 + row.astype(np.int64) * 104729) % 1021
        texture *= (1.0 + tile_jitter * (2.0 * rng.random(1021, dtype=np.float32) - 1.0))[key]
        fx, fy = x - col * tile_m, y - row * tile_m
        edge = np.minimum(np.minimum(fx, tile_m - fx), np.minimum(fy, tile_m - fy))
        texture *= 1.0 + grout_level * np.clip(1.0 - edge / 0.003, 0.0, 1.0)
    x_lo, x_hi, y_lo, y_hi = float(np.nanmin(x)), float(np.nanmax(x)), float(np.nanmin(y)), float(np.nanmax(y))
    for k in range(scuffs):
        cx, cy = rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)
        tape = k % 7 == 0  # a bright, thin strip of tape
        length = rng.uniform(0.1, 0.5) if tape else rng.uniform(0.02, 0.3)
        width = 0.015 if tape else length * rng.uniform(0.2, 1.0)
        level = 3.0 if tape else scuff_level * rng.uniform(-1.0, 1.0)
        a = rng.uniform(0.0, math.pi)
        dx, dy = x - np.float32(cx), y - np.float32(cy)
        along = dx * np.float32(math.cos(a)) + dy * np.float32(math.sin(a))
        across = dy * np.float32(math.cos(a)) - dx * np.float32(math.sin(a))
        shape = (along / np.float32(0.5 * length)) ** 2 + (across / np.float32(0.5 * width)) ** 2
        texture += np.float32(level) * np.clip(1.2 - shape, 0.0, 1.0).clip(0.0, 1.0)
    return np.maximum(texture, 0.05)


def lighting_gain(width: int, height: int, strength: float, spots: int = 0, spot_gain: float = 0.0,
                  seed: int = 0) -> np.ndarray:
    """Return the illumination gain (float32 (H, W), at most 1): a left-right gradient, a vignette, spots.

    ``strength`` in [0, 1): the gain falls by ``strength`` across the image and by ``strength / 2``
    towards the corners; ``spots`` lamps (each a Gaussian a sixth of the image wide) add up to
    ``spot_gain`` there; the result is normalised to a maximum of 1.
    """
    u = np.linspace(0.0, 1.0, width, dtype=np.float32)
    v = np.linspace(-1.0, 1.0, height, dtype=np.float32)
    r2 = ((2.0 * u - 1.0)[None, :] ** 2 + v[:, None] ** 2) / 2.0
    gain = ((1.0 - strength * u)[None, :] * (1.0 - 0.5 * strength * r2)).astype(np.float32)
    if spots and spot_gain > 0.0:
        rng = np.random.default_rng([seed, 0x5907])
        cols, rows = np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32)
        for _ in range(spots):
            cu, cv, s = rng.uniform(0, width), rng.uniform(0, height), width / 6.0 * rng.uniform(0.6, 1.4)
            gain += spot_gain * np.exp(-((cols[None, :] - cu) ** 2 + (rows[:, None] - cv) ** 2) / (2.0 * s * s))
        gain /= gain.max()
    return gain


def light_factor(frame: int, fps: float, change: float, period_s: float) -> float:
    """Return the whole-frame light factor (<= 1) at ``frame``: a slow swell of ``change`` (fraction)."""
    if change <= 0.0:
        return 1.0
    t = frame / fps
    return 1.0 - change * 0.5 * (1.0 - math.cos(2.0 * math.pi * t / period_s) * math.cos(0.37 * t))


def bayer_sensor(image: np.ndarray, read_sigma: float, shot: float, seed: int, frame: int) -> np.ndarray:
    """Return ``image`` as a colour sensor sees it: an RGGB mosaic with read and shot noise, demosaiced.

    Noise variance (grey levels^2) is ``read_sigma^2 + shot * level``; the channels' gains differ
    (R 0.85, G 1, B 0.75, as before white balance).
    """
    grey = image[:, :, 0].astype(np.float32) if image.ndim == 3 else image.astype(np.float32)
    gains = np.ones(grey.shape, np.float32)
    gains[0::2, 0::2], gains[1::2, 1::2] = 0.85, 0.75  # R at even rows/cols, B at odd rows/cols
    raw = grey * gains
    rng = np.random.default_rng([seed, frame, 0xBA7E])
    raw += rng.standard_normal(raw.shape, dtype=np.float32) * np.sqrt(read_sigma ** 2 + shot * raw)
    mosaic = np.clip(np.rint(raw), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(cv2.cvtColor(mosaic, cv2.COLOR_BayerRG2BGR))


def jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    """Return ``image`` encoded as JPEG at ``quality`` (1-100) and decoded again (OpenCV)."""
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return np.asarray(cv2.imdecode(data, cv2.IMREAD_COLOR))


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
