"""Robot marker detection in overhead images, and detections to world coordinates.

Two marker modes: ``position`` (identical bright discs on a dark floor, each with a smaller heading
dot) and ``aruco`` (robot k carries ArUco id k, its "up" edge towards the robot's front). Images are
8-bit OpenCV arrays, BGR (H, W, 3) or grey (H, W); pixel (u, v) = (column, row). An image heading
``heading_px`` is the angle of the forward direction in the image, ``atan2(dv, du)`` in rad (v grows
downwards, so it turns clockwise on screen); NaN when a marker shows none.

A black or featureless frame is not an error: it gives an empty list. A frame of the wrong dtype or
shape raises ``FrameError``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from flocking_core.vision.camera import Calibration

WorldDetector = Callable[[np.ndarray], "tuple[np.ndarray, np.ndarray | None]"]  # image -> (poses (m, 3), ids)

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


@dataclass(frozen=True)
class PositionConfig:
    """Thresholds of the ``position`` detector, in pixels and grey levels.

    ``window_px`` is the side of the local-background window (several body diameters, odd), ``offset``
    how much brighter than the local background a marker pixel is; bodies have an area in
    [min_body_px, max_body_px], heading dots in [min_dot_px, min_body_px); a dot belongs to the nearest
    body within ``dot_reach`` body radii of its centre. A dot may also be drawn inside the body: darker
    (a hole) or brighter than the body by ``inner_contrast`` grey levels.
    """

    window_px: int = 101
    offset: float = 55.0
    min_body_px: float = 150.0
    max_body_px: float = 20000.0
    min_dot_px: float = 6.0
    dot_reach: float = 1.8
    inner_contrast: float = 40.0

    def __post_init__(self) -> None:
        """Reject impossible thresholds."""
        if self.window_px < 3 or self.window_px % 2 == 0:
            raise ValueError(f"PositionConfig.window_px must be odd and >= 3, got {self.window_px}")
        if not 0 < self.min_dot_px < self.min_body_px < self.max_body_px:
            raise ValueError("PositionConfig: need 0 < min_dot_px < min_body_px < max_body_px, got "
                             f"{self.min_dot_px}, {self.min_body_px}, {self.max_body_px}")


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


def _foreground(gray: np.ndarray, config: PositionConfig) -> tuple[np.ndarray, np.ndarray]:
    """Return the 0/255 mask of pixels brighter than the local background by ``config.offset``, and the excess.

    The background is a box mean over ``window_px`` computed at quarter resolution (cheap at 1080p).
    """
    smooth = cv2.GaussianBlur(gray, (3, 3), 0)
    small = cv2.resize(smooth, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA)
    window = max(3, config.window_px // 4) | 1
    background = cv2.blur(small, (window, window))
    background = cv2.resize(background, (gray.shape[1], gray.shape[0]), interpolation=cv2.INTER_LINEAR)
    excess = cv2.subtract(smooth, background)
    _, mask = cv2.threshold(excess, config.offset, 255, cv2.THRESH_BINARY)
    return mask, excess


def _blobs(mask: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Return the outer contours of the mask's blobs (holes' contents included) and their pixel areas.

    Contours rather than connected components: 0.5 ms instead of 15-25 ms on a 1080p frame. The
    pixel count of a blob is about its boundary polygon's area + half its perimeter + 1.
    """
    contours, hierarchy = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if hierarchy is None:
        return [], np.zeros(0)
    outer = [c for c, h in zip(contours, hierarchy[0]) if h[3] < 0]
    areas = np.array([cv2.contourArea(c) + cv2.arcLength(c, True) / 2 + 1 for c in outer])
    return outer, areas


def _inner_dot(gray: np.ndarray, body: np.ndarray, filled: np.ndarray, box: tuple[int, int, int, int],
               config: PositionConfig) -> tuple[float, float] | None:
    """Return the (u, v) of a dot inside a body (a hole, or a brighter patch), or None if it has none."""
    x, y, w, h = box
    holes = cv2.subtract(filled, body)
    if np.count_nonzero(holes) < config.min_dot_px:
        patch = gray[y:y + h, x:x + w]
        values = patch[body > 0]
        top = float(values.max())
        median = float(np.median(values))
        if top - median < config.inner_contrast:
            return None
        holes = np.where((patch > (top + median) / 2) & (body > 0), np.uint8(255), np.uint8(0))
        if np.count_nonzero(holes) < config.min_dot_px:
            return None
    moments = cv2.moments(holes, binaryImage=True)
    return x + moments["m10"] / moments["m00"], y + moments["m01"] / moments["m00"]


def _nearest(points: np.ndarray, u: float, v: float, reach: float) -> tuple[float, float] | None:
    """Return the point (u, v) of ``points`` (m, 2) nearest to (u, v) if within ``reach`` px, else None."""
    if not len(points):
        return None
    dist = np.hypot(points[:, 0] - u, points[:, 1] - v)
    k = int(np.argmin(dist))
    return (float(points[k, 0]), float(points[k, 1])) if dist[k] <= reach else None


def detect_position(image: np.ndarray, config: PositionConfig | None = None) -> list[Detection]:
    """Find the bright body discs and their heading dots in ``image`` (``position`` mode).

    Returns one Detection per body (its centre is the centroid of the body with its holes filled, so a
    dark ring or hole around the dot does not bias it), marker_id -1, heading NaN when no dot is found.
    Robust to a smooth lighting gradient (the threshold is relative to the local background) and to
    pixel noise.
    """
    config = config or PositionConfig()
    gray = to_gray(image)
    mask, excess = _foreground(gray, config)
    contours, areas = _blobs(mask)
    dots = [c for c, a in zip(contours, areas) if config.min_dot_px <= a < config.min_body_px]
    dot_xy = np.array([_centroid(excess, c) for c in dots]).reshape(-1, 2)
    found: list[Detection] = []
    for contour, area in zip(contours, areas):
        if not config.min_body_px <= area <= config.max_body_px:
            continue
        x, y, w, h = cv2.boundingRect(contour)
        filled = np.zeros((h, w), np.uint8)
        cv2.drawContours(filled, [contour], -1, 255, thickness=cv2.FILLED, offset=(-x, -y))
        body = cv2.bitwise_and(filled, mask[y:y + h, x:x + w])
        m = cv2.moments(filled, binaryImage=True)
        u, v = x + m["m10"] / m["m00"], y + m["m01"] / m["m00"]
        reach = config.dot_reach * math.sqrt(m["m00"] / math.pi)
        dot = _nearest(dot_xy, u, v, reach) or _inner_dot(gray, body, filled, (x, y, w, h), config)
        heading = math.atan2(dot[1] - v, dot[0] - u) if dot is not None else math.nan
        found.append(Detection(float(u), float(v), heading, -1, float(m["m00"])))
    return found


def _centroid(excess: np.ndarray, contour: np.ndarray) -> tuple[float, float]:
    """Return the centroid (u, v) px of a small blob's bounding box, weighted by brightness above the background.

    More precise than the centroid of its thresholded pixels (rendered frames: heading RMS 1.2 deg
    instead of 1.4 deg); not grown beyond the box, where a bright body around the dot would pull it.
    """
    x, y, w, h = cv2.boundingRect(contour)
    m = cv2.moments(excess[y:y + h, x:x + w], binaryImage=False)
    return x + m["m10"] / m["m00"], y + m["m01"] / m["m00"]


def _dictionary(name: str) -> cv2.aruco.Dictionary:
    """Return the predefined ArUco dictionary called ``name`` (e.g. "DICT_4X4_50"); ValueError if unknown."""
    code = getattr(cv2.aruco, name, None) if name.startswith("DICT_") else None
    if not isinstance(code, int):
        raise ValueError(f"unknown ArUco dictionary {name!r} (e.g. DICT_4X4_50)")
    return cv2.aruco.getPredefinedDictionary(code)


_DETECTORS: dict[str, cv2.aruco.ArucoDetector] = {}
# Small tags: a 0.16 m tag 4.5 m below a 1080p camera is about 22 px wide (OpenCV's default minimum
# perimeter, 3 % of the image's larger side, loses some); two threshold windows (3, 13 px) instead of
# three (3, 13, 23) find them all in half the time; contour corner refinement is 3x as accurate as
# sub-pixel refinement on such small tags (0.07 px vs 0.23 px RMS centre error on rendered frames).
ARUCO_MIN_PERIMETER = 0.01
ARUCO_WINDOWS_PX = (3, 13)


def aruco_corners(image: np.ndarray, dictionary: str = "DICT_4X4_50") -> tuple[np.ndarray, np.ndarray]:
    """Return the corners (m, 4, 2) px (marker's top-left, top-right, bottom-right, bottom-left) and ids (m,)."""
    gray = to_gray(image)
    if dictionary not in _DETECTORS:
        parameters = cv2.aruco.DetectorParameters()
        parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_CONTOUR
        parameters.minMarkerPerimeterRate = ARUCO_MIN_PERIMETER
        parameters.adaptiveThreshWinSizeMin, parameters.adaptiveThreshWinSizeMax = ARUCO_WINDOWS_PX
        parameters.adaptiveThreshWinSizeStep = ARUCO_WINDOWS_PX[1] - ARUCO_WINDOWS_PX[0]
        _DETECTORS[dictionary] = cv2.aruco.ArucoDetector(_dictionary(dictionary), parameters)
    corners, ids, _ = _DETECTORS[dictionary].detectMarkers(gray)
    if ids is None or len(ids) == 0:
        return np.zeros((0, 4, 2)), np.zeros(0, dtype=int)
    return np.asarray(corners, dtype=float).reshape(-1, 4, 2), np.asarray(ids, dtype=int).reshape(-1)


def detect_aruco(image: np.ndarray, dictionary: str = "DICT_4X4_50") -> list[Detection]:
    """Find the ArUco tags in ``image`` (``aruco`` mode): centre = diagonals' crossing, heading = tag's up edge."""
    corners, ids = aruco_corners(image, dictionary)
    found = []
    for quad, marker in zip(corners, ids):
        p0, p1, p2, p3 = quad
        d1, d2 = p2 - p0, p3 - p1
        cross = d1[0] * d2[1] - d1[1] * d2[0]
        s = ((p1[0] - p0[0]) * d2[1] - (p1[1] - p0[1]) * d2[0]) / cross if cross else 0.5
        centre = p0 + s * d1
        top = (p0 + p1) / 2 - (p2 + p3) / 2
        area = float(cv2.contourArea(quad.astype(np.float32)))
        found.append(Detection(float(centre[0]), float(centre[1]), math.atan2(top[1], top[0]), int(marker), area))
    return found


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


def to_world(detections: list[Detection], calibration: Calibration, height: float = 0.0,
             step_px: float = 8.0) -> tuple[np.ndarray, np.ndarray]:
    """Map detections to world poses (m, 3) [x m, y m, heading rad CCW from x] and ids (m,).

    ``height`` is the marker plane's height above the floor (m). The world heading is the direction
    from the centre to a point ``step_px`` along the image heading, both mapped to the world; NaN when
    the detection has none.
    """
    if not detections:
        return np.zeros((0, 3)), np.zeros(0, dtype=int)
    cal = plane_calibration(calibration, height)
    uv = np.array([[d.u, d.v] for d in detections], dtype=float)
    heading = np.array([d.heading_px for d in detections], dtype=float)
    known = np.where(np.isfinite(heading), heading, 0.0)
    ahead = uv + step_px * np.column_stack([np.cos(known), np.sin(known)])
    xy = cal.pixels_to_world(np.vstack([uv, ahead]))
    centre, front = xy[:len(uv)], xy[len(uv):]
    world_heading = np.arctan2(front[:, 1] - centre[:, 1], front[:, 0] - centre[:, 0])
    world_heading[~np.isfinite(heading)] = np.nan
    ids = np.array([d.marker_id for d in detections], dtype=int)
    return np.column_stack([centre, world_heading]), ids


def make_detector(marker_mode: str, calibration: Calibration, marker_height: float = 0.0,
                  dictionary: str = "DICT_4X4_50", config: PositionConfig | None = None) -> WorldDetector:
    """Return the detector of ``marker_mode`` ("position" or "aruco"): image -> (world poses (m, 3), ids).

    Poses are x, y (m) and heading (rad, NaN if unknown) through ``calibration`` at the markers' height
    ``marker_height`` (m); ids are None in position mode. The tracker node and the bench use it.
    """
    if marker_mode == "position":
        def detect_discs(image: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
            return to_world(detect_position(image, config), calibration, marker_height)[0], None
        return detect_discs
    if marker_mode == "aruco":
        def detect_tags(image: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
            return to_world(detect_aruco(image, dictionary), calibration, marker_height)
        return detect_tags
    raise ValueError(f"marker_mode must be 'position' or 'aruco', got '{marker_mode}'")
