"""ArUco tags in overhead images: robot k carries id k, its "up" edge towards the robot's front (vision/markers.py).

Centre: the crossing of the tag's diagonals (the projection of its centre under perspective); heading:
the direction of its up edge. Images and headings as in ``vision.detect_common``.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from flocking_core.vision.detect_common import Detection, to_gray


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
