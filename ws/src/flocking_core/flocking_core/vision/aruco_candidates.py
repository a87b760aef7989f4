"""ArUco candidates: the quads OpenCV's ArucoDetector reads as tags and those it rejects, in bright and dim frames.

A bright frame goes to OpenCV whole (``aruco_parameters``). In a dim one (its brightest 4x4 px mean
below ``DIM_LEVEL`` grey) a tag's white quiet zone is a few tens of grey levels above black, too
little for OpenCV's threshold constant, and stretching the whole frame stretches its noise into
thousands of contours: so only the regions brighter than their surround (``bright_regions``: the
tags' quiet zones, lamps, light floor) are stretched (to ``STRETCH_LEVEL``), smoothed and searched,
with a lower threshold constant. Quads: (4, 2) px (u, v), OpenCV's corner order.
"""
from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np

# Small tags: a 0.16 m tag 4.5 m below a 1080p camera is about 22 px wide (OpenCV's default minimum
# perimeter, 3 % of the image's larger side, loses some); one threshold window of 7 px finds them (read
# or rejected) as well as OpenCV's three (3, 13, 23) in a third of the time. No corner refinement: the
# whole-tag fit (vision/aruco_fit.py) refines.
ARUCO_MIN_PERIMETER = 0.01
ARUCO_WINDOWS_PX = (7, 7)
DIM_LEVEL = 128.0  # a frame whose brightest 4x4 px mean is below this grey is dim
REGION_POOL_PX = 4  # dim frames: bright regions found on a 4x4 px max-pooled frame,
REGION_RATIO = 1.6  # brighter than this many times their surround (a box of REGION_SURROUND pooled px)
REGION_SURROUND = 31
REGION_PAD_PX = 20  # each region searched with this margin
MAX_REGION_AREA = 0.3  # regions covering more of the frame than this: the whole frame, OpenCV's constant
STRETCH_LEVEL = 255.0  # a region is stretched so the frame's brightest 4x4 px mean reaches this grey,
DIM_BLUR_PX = 1.2  # smoothed (Gaussian sigma, px: the stretch amplifies the noise too)
DIM_THRESHOLD = 1.5  # and thresholded with this constant (OpenCV's adaptiveThreshConstant, 7): the
# regions hold few noise contours, and the fit refuses what is not a tag


def aruco_parameters(dim: bool = False) -> cv2.aruco.DetectorParameters:
    """Return OpenCV's candidate-stage parameters for small tags (``dim``: a stretched dim region's)."""
    parameters = cv2.aruco.DetectorParameters()
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
    parameters.minMarkerPerimeterRate = ARUCO_MIN_PERIMETER
    parameters.adaptiveThreshWinSizeMin, parameters.adaptiveThreshWinSizeMax = ARUCO_WINDOWS_PX
    parameters.adaptiveThreshWinSizeStep = max(ARUCO_WINDOWS_PX[1] - ARUCO_WINDOWS_PX[0], 1)
    if dim:
        parameters.adaptiveThreshConstant = DIM_THRESHOLD
    return parameters


def brightest(gray: np.ndarray) -> float:
    """Return the brightest 4x4 px mean grey of ``gray`` (a tag's white quiet zone, not a hot pixel).

    The mean of every other pixel's: as bright, in a quarter of the time.
    """
    sparse = np.ascontiguousarray(gray[::2, ::2])
    return float(cv2.resize(sparse, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA).max())


def bright_regions(gray: np.ndarray) -> list[tuple[int, int, int, int]] | None:
    """Return the boxes (u0, v0, u1, v1) px, end exclusive, of regions brighter than their surround.

    None when they cover more than ``MAX_REGION_AREA`` of the frame.
    """
    pool = REGION_POOL_PX
    pooled = cv2.dilate(gray, np.ones((pool, pool), np.uint8))[pool // 2::pool, pool // 2::pool]
    surround = cv2.blur(pooled, (REGION_SURROUND, REGION_SURROUND)).astype(np.float32)
    mask = (pooled.astype(np.float32) > REGION_RATIO * surround + 2.0).astype(np.uint8)
    _, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    height, width = gray.shape
    boxes = [(max(x * pool - REGION_PAD_PX, 0), max(y * pool - REGION_PAD_PX, 0),
              min((x + w) * pool + REGION_PAD_PX, width), min((y + h) * pool + REGION_PAD_PX, height))
             for x, y, w, h, _ in stats[1:]]
    if sum((u1 - u0) * (v1 - v0) for u0, v0, u1, v1 in boxes) > MAX_REGION_AREA * gray.size:
        return None
    return boxes


class Candidates:
    """OpenCV's ArUco stage for one dictionary, in bright frames and in dim ones."""

    def __init__(self, dictionary: cv2.aruco.Dictionary) -> None:
        """Make the bright-frame and the dim-region detectors of ``dictionary``."""
        self.bright = cv2.aruco.ArucoDetector(dictionary, aruco_parameters())
        self.dim = cv2.aruco.ArucoDetector(dictionary, aruco_parameters(dim=True))

    def find(self, gray: np.ndarray) -> tuple[list[tuple[np.ndarray, int]], list[np.ndarray]]:
        """Return the quads OpenCV reads (quad, id) and those it rejects, in image px."""
        top = brightest(gray)
        if top >= DIM_LEVEL or top <= 0.0:
            return _quads(*self.bright.detectMarkers(gray), np.zeros(2))
        boxes = bright_regions(gray)
        if boxes is None:  # bright over much of the frame: all of it, stretched, OpenCV's constant
            whole = cv2.GaussianBlur(cv2.convertScaleAbs(gray, alpha=STRETCH_LEVEL / top), (0, 0), DIM_BLUR_PX)
            return _quads(*self.bright.detectMarkers(whole), np.zeros(2))
        read: list[tuple[np.ndarray, int]] = []
        rejected: list[np.ndarray] = []
        for u0, v0, u1, v1 in boxes:
            region = cv2.convertScaleAbs(gray[v0:v1, u0:u1], alpha=STRETCH_LEVEL / top)
            found = _quads(*self.dim.detectMarkers(cv2.GaussianBlur(region, (0, 0), DIM_BLUR_PX)),
                           np.array([u0, v0], float))
            read.extend(found[0])
            rejected.extend(found[1])
        return read, rejected


def _quads(corners: Sequence[np.ndarray], ids: np.ndarray | None, rejected: Sequence[np.ndarray],
           offset: np.ndarray) -> tuple[list[tuple[np.ndarray, int]], list[np.ndarray]]:
    """Return OpenCV's read (quad, id) and rejected quads as (4, 2) float px arrays, shifted by ``offset``."""
    read = [] if ids is None else [(np.asarray(q, np.float64).reshape(4, 2) + offset, int(k))
                                   for q, k in zip(corners, np.asarray(ids).reshape(-1))]
    return read, [np.asarray(q, np.float64).reshape(4, 2) + offset for q in rejected]
