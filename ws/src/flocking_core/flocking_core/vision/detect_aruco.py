"""ArUco tags in overhead images: robot k carries id k, its "up" edge towards the robot's front (vision/markers.py).

1. Candidates: OpenCV's ArucoDetector (``aruco_parameters``) on the grey frame, gain-stretched when the
   frame is dim (its brightest pixels below ``DIM_LEVEL``), both the tags it reads and the quads it
   rejects (a small, dim or blurred tag's cells often fail its thresholded reading).
2. A rejected quad, as the tag's outline or its quiet zone's, is read by correlation with every code
   (``aruco_fit.TagBank.decode``): kept when the best code correlates at least ``MIN_CODE_SCORE`` and
   leads the second best by ``MIN_CODE_LEAD``.
3. Every tag is then fitted whole (``TagBank.fit``: cells, border and quiet zone, ECC homography):
   a fit correlating below ``MIN_FIT_SCORE`` drops a decoded quad (an OpenCV-read tag keeps its own
   corners). One detection per id (the best fit); a quad overlapping a better one is dropped.

Centre: the crossing of the tag's diagonals (the projection of its centre under perspective); heading:
the direction of its up edge. Images and headings as in ``vision.detect_common``.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from flocking_core.vision.aruco_fit import TagBank, clockwise
from flocking_core.vision.detect_common import Detection, MarkerPlane, to_gray

# Small tags: a 0.16 m tag 4.5 m below a 1080p camera is about 22 px wide (OpenCV's default minimum
# perimeter, 3 % of the image's larger side, loses some); two threshold windows (3, 13 px) instead of
# three (3, 13, 23) find them all in half the time. OpenCV's corner refinement is not used: the fit is
# the refinement.
ARUCO_MIN_PERIMETER = 0.01
ARUCO_WINDOWS_PX = (7, 7)
DIM_LEVEL = 128.0  # a frame whose brightest 4x4 px are below this grey is dim: stretched first,
STRETCH_LEVEL = 255.0  # its brightest 4x4 px to this grey,
DIM_BLUR_PX = 1.0  # smoothed (Gaussian sigma, px: the stretch amplifies the noise too)
DIM_THRESHOLD = 4.0  # and thresholded with this constant (OpenCV's adaptiveThreshConstant, 7)
MIN_CODE_SCORE = 0.55  # a rejected quad's best code: least correlation with the patch
MIN_CODE_LEAD = 0.01  # ... and least lead over the second best code or rotation
CLEAR_CODE = (0.8, 0.05)  # a read below this score or lead is read again after fitting any tag's border
MIN_BORDER_FIT = 0.5  # ... if that fit correlates at least this
MIN_FIT_SCORE = 0.75  # least correlation of a decoded quad's fitted tag
MIN_FIT_LEAD = 0.06  # read again from the fitted corners: the same code and rotation, leading by this
MIN_SIDE_PX = 9.0  # a decoded quad's least side (px): 1.5 px per cell
QUAD_SCALES = (1.0, 0.9, 0.8, 0.7, 0.6)  # without a plane: a rejected quad shrunk by each of these
SIZE_RANGE = (0.7, 1.4)  # with a marker plane: a tag's area on it within these fractions of aruco_side^2
TAG_SCALES = (0.5, 1.2)  # with a plane: a rejected quad shrunk or grown by at most these to a tag's size
MAX_FIT_SHIFT = 0.25  # a fit moving a corner farther than this (tag sides) is refused


def _dictionary(name: str) -> cv2.aruco.Dictionary:
    """Return the predefined ArUco dictionary called ``name`` (e.g. "DICT_4X4_50"); ValueError if unknown."""
    code = getattr(cv2.aruco, name, None) if name.startswith("DICT_") else None
    if not isinstance(code, int):
        raise ValueError(f"unknown ArUco dictionary {name!r} (e.g. DICT_4X4_50)")
    return cv2.aruco.getPredefinedDictionary(code)


def aruco_parameters(dim: bool = False) -> cv2.aruco.DetectorParameters:
    """Return OpenCV's candidate-stage parameters for small tags (no corner refinement: the fit refines).

    ``dim``: for a stretched dim frame (``stretched``), a lower threshold constant (``DIM_THRESHOLD``).
    """
    parameters = cv2.aruco.DetectorParameters()
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
    parameters.minMarkerPerimeterRate = ARUCO_MIN_PERIMETER
    parameters.adaptiveThreshWinSizeMin, parameters.adaptiveThreshWinSizeMax = ARUCO_WINDOWS_PX
    parameters.adaptiveThreshWinSizeStep = max(ARUCO_WINDOWS_PX[1] - ARUCO_WINDOWS_PX[0], 1)
    if dim:
        parameters.adaptiveThreshConstant = DIM_THRESHOLD
    return parameters


_DETECTORS: dict[str, tuple[cv2.aruco.ArucoDetector, cv2.aruco.ArucoDetector, TagBank]] = {}


def _detector(dictionary: str) -> tuple[cv2.aruco.ArucoDetector, cv2.aruco.ArucoDetector, TagBank]:
    """Return the (cached) OpenCV detectors (bright, dim frames) and the code bank of ``dictionary``."""
    if dictionary not in _DETECTORS:
        tags = _dictionary(dictionary)
        _DETECTORS[dictionary] = (cv2.aruco.ArucoDetector(tags, aruco_parameters()),
                                  cv2.aruco.ArucoDetector(tags, aruco_parameters(dim=True)), TagBank(tags))
    return _DETECTORS[dictionary]


def stretched(gray: np.ndarray) -> np.ndarray | None:
    """Return ``gray`` scaled so its brightest reaches ``STRETCH_LEVEL`` and smoothed, if it is dim; else None.

    Brightest: the brightest 4x4 px mean (a tag's white quiet zone, not a hot pixel).
    """
    top = float(cv2.resize(gray, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA).max())
    if top >= DIM_LEVEL or top <= 0.0:
        return None
    return cv2.GaussianBlur(cv2.convertScaleAbs(gray, alpha=STRETCH_LEVEL / top), (0, 0), DIM_BLUR_PX)


def plane_areas(quads: np.ndarray, plane: MarkerPlane) -> np.ndarray:
    """Return the areas (m,) m^2 on ``plane`` of quads (m, 4, 2) px."""
    xy = plane.to_world(np.asarray(quads, np.float64).reshape(-1, 2)).reshape(-1, 4, 2)
    x, y = xy[:, :, 0], xy[:, :, 1]
    return np.asarray(0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)))


def tag_sized(quads: np.ndarray, plane: MarkerPlane | None) -> np.ndarray:
    """Return (m,) whether quads (m, 4, 2) px are tag-sized: on ``plane`` within ``SIZE_RANGE`` of the tag."""
    if plane is None or len(quads) == 0:
        return np.ones(len(quads), dtype=bool)
    ratio = plane_areas(quads, plane) / plane.geometry.aruco_side ** 2
    return np.asarray((ratio >= SIZE_RANGE[0]) & (ratio <= SIZE_RANGE[1]))


def hypotheses(quad: np.ndarray, plane: MarkerPlane | None) -> list[np.ndarray]:
    """Return the tag outlines a rejected quad (4, 2) px may stand for (clockwise).

    OpenCV's quad of a blurred tag is often its quiet zone's outline or wider: without a plane it is
    shrunk by each of ``QUAD_SCALES``; with one, to the tag's area on the plane (if that is a shrink
    by ``TAG_SCALES``).
    """
    quad = clockwise(np.asarray(quad, np.float64).reshape(4, 2))
    centre = quad.mean(axis=0)
    if plane is None:
        scales = list(QUAD_SCALES)
    else:
        scale = plane.geometry.aruco_side / math.sqrt(max(float(plane_areas(quad[None], plane)[0]), 1e-12))
        scales = [scale] if TAG_SCALES[0] <= scale <= TAG_SCALES[1] else []
    return [centre + scale * (quad - centre) for scale in scales]


def _decoded(bank: TagBank, gray: np.ndarray, rejected: list[np.ndarray],
             plane: MarkerPlane | None) -> list[tuple[np.ndarray, int]]:
    """Return the rejected quads that read as a code clearly: (corners in the tag's order (4, 2), id).

    Of a quad's hypotheses (``hypotheses``), the best read.
    """
    quads, owner = [], []
    for n, quad in enumerate(rejected):
        for outline in hypotheses(quad, plane):
            if min(np.hypot(*(np.roll(outline, -1, axis=0) - outline).T)) >= MIN_SIDE_PX:
                quads.append(outline)
                owner.append(n)
    codes, rotations, scores = bank.decode(gray, np.array(quads))
    best: dict[int, int] = {}
    for i, n in enumerate(owner):
        if n not in best or scores[i, 0] > scores[best[n], 0]:
            best[n] = i
    found = []
    for i in best.values():
        quad, code, rotation, score = quads[i], int(codes[i]), int(rotations[i]), scores[i]
        if score[0] < CLEAR_CODE[0] or score[1] < CLEAR_CODE[1]:  # a weak read: fit any tag's border first
            fit = bank.fit(gray, quad, -1, plane)
            if fit is not None and fit[1] >= MIN_BORDER_FIT:
                again = bank.decode(gray, fit[0][None])
                if again[2][0, 0] > score[0]:
                    quad, code, rotation, score = fit[0], int(again[0][0]), int(again[1][0]), again[2][0]
        if score[0] >= MIN_CODE_SCORE and score[1] >= MIN_CODE_LEAD:
            found.append((np.roll(quad, -rotation, axis=0), code))
    return found


def _fitted(bank: TagBank, gray: np.ndarray, quad: np.ndarray, marker: int, read: bool,
            plane: MarkerPlane | None) -> tuple[np.ndarray, float]:
    """Return the fitted corners of tag ``marker`` and the fit's correlation (-1 when it is refused).

    A fit must stay near ``quad`` and tag-sized; a decoded quad's must also correlate ``MIN_FIT_SCORE``
    and read again as the same code. A tag OpenCV ``read`` keeps its own corners when the fit fails
    (correlation 0).
    """
    fit = bank.fit(gray, quad, marker, plane)
    side = float(np.linalg.norm(quad[0] - quad[2])) / math.sqrt(2.0)
    if fit is not None and fit[1] >= (0.0 if read else MIN_FIT_SCORE) and tag_sized(fit[0][None], plane)[0] and \
            float(np.max(np.hypot(*(fit[0] - quad).T))) <= MAX_FIT_SHIFT * side:
        if read:
            return fit
        code, rotation, scores = bank.decode(gray, fit[0][None])
        if code[0] == marker and rotation[0] == 0 and scores[0, 1] >= MIN_FIT_LEAD:
            return fit
    return quad, 0.0 if read else -1.0


def aruco_corners(image: np.ndarray, dictionary: str = "DICT_4X4_50",
                  plane: MarkerPlane | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Return the corners (m, 4, 2) px (marker's top-left, top-right, bottom-right, bottom-left) and ids (m,).

    With a ``plane`` (the calibrated marker plane and the tags' size) only tag-sized quads are kept.
    """
    gray = to_gray(image)
    bright, dim, bank = _detector(dictionary)
    dimmed = stretched(gray)
    corners, ids, rejected = bright.detectMarkers(gray) if dimmed is None else dim.detectMarkers(dimmed)
    read = [] if ids is None else [(np.asarray(q, np.float64).reshape(4, 2), int(k))
                                   for q, k in zip(corners, np.asarray(ids).reshape(-1))]
    found: list[tuple[float, np.ndarray, int]] = []
    for quad, marker, by_opencv in [(q, k, True) for q, k in read] + \
                                   [(q, k, False) for q, k in _decoded(bank, gray, list(rejected), plane)]:
        fitted, score = _fitted(bank, gray, quad, marker, by_opencv, plane)
        if score >= 0.0 and tag_sized(fitted[None], plane)[0]:
            found.append((score + (1.0 if by_opencv else 0.0), fitted, marker))
    return _unique(found)


def _unique(found: list[tuple[float, np.ndarray, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Keep, best score first, one quad per id and none whose centre lies inside a kept one."""
    kept: list[tuple[np.ndarray, int]] = []
    for _, quad, marker in sorted(found, key=lambda item: -item[0]):
        centre = quad.mean(axis=0)
        if any(k == marker or cv2.pointPolygonTest(q.astype(np.float32), (float(centre[0]), float(centre[1])),
                                                   False) >= 0 for q, k in kept):
            continue
        kept.append((quad, marker))
    if not kept:
        return np.zeros((0, 4, 2)), np.zeros(0, dtype=int)
    return np.array([q for q, _ in kept], dtype=float), np.array([k for _, k in kept], dtype=int)


def crossing(quad: np.ndarray) -> np.ndarray:
    """Return the crossing (2,) of the diagonals of ``quad`` (4, 2): a tag's centre under perspective."""
    p0, p1, p2, p3 = quad
    d1, d2 = p2 - p0, p3 - p1
    cross = d1[0] * d2[1] - d1[1] * d2[0]
    s = ((p1[0] - p0[0]) * d2[1] - (p1[1] - p0[1]) * d2[0]) / cross if cross else 0.5
    return np.asarray(p0 + s * d1)


def centre_and_heading(quad: np.ndarray, plane: MarkerPlane | None) -> tuple[np.ndarray, float]:
    """Return a tag's centre (u, v) px and image heading (rad) from its corners (4, 2) px (its own order).

    With a ``plane`` both are found on it (the lens bends the tag's diagonals in the image) and mapped back.
    """
    if plane is None:
        top = (quad[0] + quad[1]) / 2 - (quad[2] + quad[3]) / 2
        return crossing(quad), math.atan2(top[1], top[0])
    xy = plane.to_world(quad)
    centre = crossing(xy)
    top = (xy[0] + xy[1]) / 2 - (xy[2] + xy[3]) / 2
    ahead = centre + 0.01 * top / max(float(np.linalg.norm(top)), 1e-12)
    uv = plane.to_pixels(np.array([centre, ahead]))
    return uv[0], math.atan2(uv[1, 1] - uv[0, 1], uv[1, 0] - uv[0, 0])


def detect_aruco(image: np.ndarray, dictionary: str = "DICT_4X4_50",
                 plane: MarkerPlane | None = None) -> list[Detection]:
    """Find the ArUco tags in ``image`` (``aruco`` mode): centre = diagonals' crossing, heading = tag's up edge.

    ``plane``: the calibrated marker plane and the tags' size (``MarkerGeometry.aruco_side``); with it a
    quad whose area on the plane is not a tag's is refused, and centre and heading are found on the plane.
    """
    corners, ids = aruco_corners(image, dictionary, plane)
    found = []
    for quad, marker in zip(corners, ids):
        centre, heading = centre_and_heading(quad, plane)
        area = float(cv2.contourArea(quad.astype(np.float32)))
        found.append(Detection(float(centre[0]), float(centre[1]), heading, int(marker), area))
    return found
