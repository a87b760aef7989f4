"""Robot marker detection in overhead images, and detections to world coordinates.

Two marker modes (sizes: ``vision.markers.MarkerGeometry``): ``position`` (identical bright discs, each
with a heading dot in a dark ring; ``vision.detect_position``) and ``aruco`` (robot k carries ArUco id
k, its "up" edge towards the robot's front; ``vision.detect_aruco``). Images are 8-bit OpenCV arrays,
BGR (H, W, 3) or grey (H, W); pixel (u, v) = (column, row); image headings as in
``vision.detect_common``.

A black or featureless frame is not an error: it gives an empty list. A frame of the wrong dtype or
shape raises ``FrameError``.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from flocking_core.vision.camera import Calibration
from flocking_core.vision.detect_aruco import ARUCO_MIN_PERIMETER, ARUCO_WINDOWS_PX, aruco_corners, detect_aruco
from flocking_core.vision.detect_common import (
    Detection,
    FrameError,
    MarkerPlane,
    check_image,
    plane_calibration,
    to_gray,
)
from flocking_core.vision.detect_position import PositionConfig, detect_position
from flocking_core.vision.markers import MarkerGeometry

__all__ = ["ARUCO_MIN_PERIMETER", "ARUCO_WINDOWS_PX", "Detection", "FrameError", "MarkerPlane", "PositionConfig",
           "WorldDetector", "aruco_corners", "check_image", "detect_aruco", "detect_position", "make_detector",
           "plane_calibration", "to_gray", "to_world"]

WorldDetector = Callable[[np.ndarray], "tuple[np.ndarray, np.ndarray | None]"]  # image -> (poses (m, 3), ids)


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
                  dictionary: str = "DICT_4X4_50", config: PositionConfig | None = None,
                  geometry: MarkerGeometry | None = None) -> WorldDetector:
    """Return the detector of ``marker_mode`` ("position" or "aruco"): image -> (world poses (m, 3), ids).

    Poses are x, y (m) and heading (rad, NaN if unknown) through ``calibration`` at the markers' height
    ``marker_height`` (m); ids are None in position mode. Position markers are measured on the
    calibrated marker plane with the sizes of ``geometry`` (default: ``MarkerGeometry()``) and the
    thresholds of ``config``. The tracker node and the benches use it.
    """
    if marker_mode == "position":
        plane = MarkerPlane(calibration, marker_height, geometry)
        config = config or PositionConfig()

        def detect_discs(image: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
            return to_world(detect_position(image, config, plane), calibration, marker_height)[0], None
        return detect_discs
    if marker_mode == "aruco":
        tags = MarkerPlane(calibration, marker_height, geometry)

        def detect_tags(image: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
            return to_world(detect_aruco(image, dictionary, tags), calibration, marker_height)
        return detect_tags
    raise ValueError(f"marker_mode must be 'position' or 'aruco', got '{marker_mode}'")
