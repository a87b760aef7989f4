"""What both marker detectors share: frame checks, the Detection record and the calibrated marker plane.

Images are 8-bit OpenCV arrays, BGR (H, W, 3) or grey (H, W); pixel (u, v) = (column, row). An image
heading ``heading_px`` is the angle of the forward direction in the image, ``atan2(dv, du)`` in rad (v
grows downwards, so it turns clockwise on screen); NaN when a marker shows none. World: REP-103 metres
on the marker plane (``height`` m above the floor).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from flocking_core.vision.camera import Calibration
from flocking_core.vision.markers import MarkerGeometry


class FrameError(ValueError):
    """An image that is not an 8-bit BGR or grey frame."""


@dataclass(frozen=True)
class Detection:
    """One marker seen in an image: centre (u, v) px, image heading rad (NaN if none), id (-1 = none), area px^2."""

    u: float
    v: float
    heading_px: float
    marker_id: int
    area_px: float


def check_image(image: object) -> np.ndarray:
    """Return ``image`` if it is a uint8 (H, W), (H, W, 1), (H, W, 3) BGR or (H, W, 4) BGRA frame, else FrameError."""
    if not isinstance(image, np.ndarray):
        raise FrameError(f"frame must be an 8-bit numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise FrameError(f"frame must be 8-bit (uint8), got dtype {image.dtype}")
    if image.ndim != 2 and not (image.ndim == 3 and image.shape[2] in (1, 3, 4)):
        raise FrameError(f"frame must be (H, W) grey or (H, W, 3) BGR, got shape {image.shape}")
    return image


def to_gray(image: object) -> np.ndarray:
    """Return ``image`` as a grey uint8 (H, W) array; FrameError naming what is wrong otherwise."""
    image = check_image(image)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 2:
        gray = image
    else:
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if gray.shape[0] < 8 or gray.shape[1] < 8:
        raise FrameError(f"frame is too small: {gray.shape[1]}x{gray.shape[0]} px")
    return np.ascontiguousarray(gray)


def plane_calibration(calibration: Calibration, height: float) -> Calibration:
    """Return ``calibration`` re-aimed at the plane z = ``height`` m (the markers on the robots' tops).

    The floor homography H = inv(s K [r1 r2 t]) gives the camera pose; the plane at height h maps through
    K [r1 r2 (t + h r3)]. Without it a marker 0.1 m up, 3 m off the optical axis of a camera 4.5 m up
    lands about 7 cm off.
    """
    if height == 0.0:
        return calibration
    m = np.linalg.inv(calibration.K) @ np.linalg.inv(calibration.H)
    scale = 1.0 / np.linalg.norm(m[:, 0])
    if m[2, 2] * scale < 0:
        scale = -scale
    r1, r2, t = m[:, 0] * scale, m[:, 1] * scale, m[:, 2] * scale
    plane = calibration.K @ np.column_stack([r1, r2, t + height * np.cross(r1, r2)])
    return dataclasses.replace(calibration, H=np.linalg.inv(plane / plane[2, 2]))


class MarkerPlane:
    """The markers' plane seen by a calibrated camera: pixels <-> plane metres, and the markers' sizes (m)."""

    def __init__(self, calibration: Calibration, height: float = 0.0, geometry: MarkerGeometry | None = None):
        """Aim ``calibration`` at the plane ``height`` m above the floor, carrying markers of ``geometry``."""
        self.calibration = plane_calibration(calibration, height)
        self.height = height
        self.geometry = geometry or MarkerGeometry()

    def to_world(self, uv: np.ndarray) -> np.ndarray:
        """Map distorted pixels (N, 2) to plane points (N, 2) m."""
        return self.calibration.pixels_to_world(uv)

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Map plane points (N, 2) m to distorted pixels (N, 2)."""
        return self.calibration.world_to_pixels(xy)

    def pixel_area(self, uv: np.ndarray) -> np.ndarray:
        """Return the plane area (m^2, (N,)) of one pixel at each of the pixels ``uv`` (N, 2)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        xy = self.to_world(np.vstack([uv, uv + [1.0, 0.0], uv + [0.0, 1.0]])).reshape(3, -1, 2)
        du, dv = xy[1] - xy[0], xy[2] - xy[0]
        return np.asarray(np.abs(du[:, 0] * dv[:, 1] - du[:, 1] * dv[:, 0]))
