"""ArUco tags in overhead images: robot k carries id k, its "up" edge towards the robot's front (vision/markers.py).

1. Candidates (``vision.aruco_candidates``): the quads OpenCV's ArucoDetector reads as tags and those
   it rejects (a small, dim or blurred tag's cells often fail its thresholded reading); in a dim frame
   only its bright regions, stretched.
2. A rejected quad, taken as the tag's outline or (blurred) its quiet zone's (``hypotheses``), is read
   by correlation with every code (``aruco_fit.TagBank.decode``); a weak read is read again after
   fitting any tag's border to it. Kept when the best code correlates ``MIN_CODE_SCORE`` and leads the
   second best by ``MIN_CODE_LEAD``.
3. Every tag is then fitted whole (``TagBank.fit``: cells, border and quiet zone; on the marker plane
   when there is one). A decoded quad's fit must correlate ``MIN_FIT_SCORE`` and read again as the same
   code, clearly (``MIN_FIT_LEAD``); an OpenCV-read tag keeps its own corners if its fit fails. With a
   plane every tag must be tag-sized on it (``SIZE_RANGE``). One detection per id (the best fit); a
   quad whose centre lies inside a better one is dropped.

Centre: the crossing of the tag's diagonals on the marker plane (in the image without one); heading:
the direction of its up edge. Images and headings as in ``vision.detect_common``.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from flocking_core.vision.aruco_candidates import ARUCO_MIN_PERIMETER, ARUCO_WINDOWS_PX, Candidates
from flocking_core.vision.aruco_fit import TagBank, clockwise
from flocking_core.vision.detect_common import Detection, MarkerPlane, to_gray

__all__ = ["ARUCO_MIN_PERIMETER", "ARUCO_WINDOWS_PX", "aruco_corners", "detect_aruco", "tag_sized"]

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


_DETECTORS: dict[str, tuple[Candidates, TagBank]] = {}


def _detector(dictionary: str) -> tuple[Candidates, TagBank]:
    """Return the (cached) OpenCV stage and code bank of ``dictionary``."""
    if dictionary not in _DETECTORS:
        tags = _dictionary(dictionary)
        _DETECTORS[dictionary] = Candidates(tags), TagBank(tags)
    return _DETECTORS[dictionary]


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


def hypotheses(rejected: list[np.ndarray], plane: MarkerPlane | None) -> tuple[list[np.ndarray], list[int]]:
    """Return the tag outlines (4, 2) px, clockwise, rejected quads may stand for, and whose each is.

    OpenCV's quad of a blurred tag is often its quiet zone's outline or wider: without a plane each is
    shrunk by each of ``QUAD_SCALES``; with one, to the tag's area on the plane (if that is a shrink or
    growth within ``TAG_SCALES``). Outlines with a side under ``MIN_SIDE_PX`` are left out.
    """
    quads = [clockwise(np.asarray(q, np.float64).reshape(4, 2)) for q in rejected]
    if plane is None:
        scales = [list(QUAD_SCALES)] * len(quads)
    else:
        areas = plane_areas(np.array(quads), plane) if quads else np.zeros(0)
        sizes = plane.geometry.aruco_side / np.sqrt(np.maximum(areas, 1e-12))
        scales = [[size] if TAG_SCALES[0] <= size <= TAG_SCALES[1] else [] for size in sizes]
    outlines, owners = [], []
    for n, (quad, factors) in enumerate(zip(quads, scales)):
        centre = quad.mean(axis=0)
        for scale in factors:
            outline = centre + scale * (quad - centre)
            if min(np.hypot(*(np.roll(outline, -1, axis=0) - outline).T)) >= MIN_SIDE_PX:
                outlines.append(outline)
                owners.append(n)
    return outlines, owners


def _decoded(bank: TagBank, gray: np.ndarray, rejected: list[np.ndarray],
             plane: MarkerPlane | None) -> list[tuple[np.ndarray, int]]:
    """Return the rejected quads that read as a code clearly: (corners in the tag's order (4, 2), id).

    Of a quad's ``hypotheses``, the best read; a weak one (below ``CLEAR_CODE``) is read again from any
    tag's border fitted to it, if that reads better.
    """
    quads, owners = hypotheses(rejected, plane)
    codes, rotations, scores = bank.decode(gray, np.array(quads))
    best: dict[int, int] = {}
    for i, n in enumerate(owners):
        if n not in best or scores[i, 0] > scores[best[n], 0]:
            best[n] = i
    chosen = list(best.values())
    weak = [i for i in chosen if scores[i, 0] < CLEAR_CODE[0] or scores[i, 1] < CLEAR_CODE[1]]
    fits = bank.fit_all(gray, [quads[i] for i in weak], [-1] * len(weak), plane)
    refit = [(i, fit[0]) for i, fit in zip(weak, fits) if fit is not None and fit[1] >= MIN_BORDER_FIT]
    if refit:
        again = bank.decode(gray, np.array([quad for _, quad in refit]))
        for j, (i, quad) in enumerate(refit):
            if again[2][j, 0] > scores[i, 0]:
                quads[i], codes[i], rotations[i], scores[i] = quad, again[0][j], again[1][j], again[2][j]
    return [(np.roll(quads[i], -int(rotations[i]), axis=0), int(codes[i])) for i in chosen
            if scores[i, 0] >= MIN_CODE_SCORE and scores[i, 1] >= MIN_CODE_LEAD]


def _fitted(bank: TagBank, gray: np.ndarray, tags: list[tuple[np.ndarray, int, bool]],
            plane: MarkerPlane | None) -> list[tuple[float, np.ndarray, int]]:
    """Fit tags (corners in the tag's order, id, read by OpenCV); return (score, corners, id) of those kept.

    A fit must stay near its quad and be tag-sized; a decoded quad's must also correlate
    ``MIN_FIT_SCORE`` and read again as the same code, clearly. A tag OpenCV read keeps its own
    corners when its fit fails (score 0; else 1 + the fit's correlation); a decoded one is dropped.
    """
    fits = bank.fit_all(gray, [q for q, _, _ in tags], [k for _, k, _ in tags], plane)
    fitted = [quad if fit is None else fit[0] for (quad, _, _), fit in zip(tags, fits)]
    good = tag_sized(np.array(fitted), plane)
    for i, ((quad, _, read), fit) in enumerate(zip(tags, fits)):
        side = float(np.linalg.norm(quad[0] - quad[2])) / math.sqrt(2.0)
        good[i] &= fit is not None and fit[1] >= (0.0 if read else MIN_FIT_SCORE) and \
            float(np.max(np.hypot(*(fitted[i] - quad).T))) <= MAX_FIT_SHIFT * side
    decoded = [i for i, (_, _, read) in enumerate(tags) if not read and good[i]]
    codes, rotations, scores = bank.decode(gray, np.array([fitted[i] for i in decoded]))
    good[[i for j, i in enumerate(decoded) if codes[j] != tags[i][1] or rotations[j] != 0 or
          scores[j, 1] < MIN_FIT_LEAD]] = False
    kept = []
    for i, ((quad, marker, read), fit) in enumerate(zip(tags, fits)):
        if good[i] and fit is not None:
            kept.append(((1.0 if read else 0.0) + fit[1], fitted[i], marker))
        elif read:
            kept.append((0.0, quad, marker))
    return kept


def aruco_corners(image: np.ndarray, dictionary: str = "DICT_4X4_50", plane: MarkerPlane | None = None,
                  one_per_id: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Return the corners (m, 4, 2) px (marker's top-left, top-right, bottom-right, bottom-left) and ids (m,).

    With a ``plane`` (the calibrated marker plane and the tags' size) only tag-sized quads are kept.
    ``one_per_id``: the best-read quad of each id only (a robot's tag); False keeps every tag of an id
    that is seen more than once (a calibration target must see its duplicates to refuse them).
    """
    gray = to_gray(image)
    candidates, bank = _detector(dictionary)
    read, rejected = candidates.find(gray)
    tags = [(q, k, True) for q, k in read] + [(q, k, False) for q, k in _decoded(bank, gray, rejected, plane)]
    kept = _fitted(bank, gray, tags, plane)
    sized = tag_sized(np.array([quad for _, quad, _ in kept]), plane)
    return _unique([tag for tag, ok in zip(kept, sized) if ok], one_per_id)


def _unique(found: list[tuple[float, np.ndarray, int]], one_per_id: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Keep, best score first, none whose centre lies inside a kept one, and (``one_per_id``) one quad per id."""
    kept: list[tuple[np.ndarray, int]] = []
    for _, quad, marker in sorted(found, key=lambda item: -item[0]):
        centre = (float(quad[:, 0].mean()), float(quad[:, 1].mean()))
        if any((one_per_id and k == marker) or cv2.pointPolygonTest(q.astype(np.float32), centre, False) >= 0
               for q, k in kept):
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


def centres_and_headings(quads: np.ndarray, plane: MarkerPlane | None) -> tuple[np.ndarray, np.ndarray]:
    """Return tags' centres (m, 2) px and image headings (m,) rad from their corners (m, 4, 2) px (own order).

    With a ``plane`` both are found on it (the lens bends the tag's diagonals in the image) and mapped back.
    """
    if len(quads) == 0:
        return np.zeros((0, 2)), np.zeros(0)
    xy = quads if plane is None else plane.to_world(quads.reshape(-1, 2)).reshape(-1, 4, 2)
    centres = np.array([crossing(q) for q in xy])
    top = (xy[:, 0] + xy[:, 1] - xy[:, 2] - xy[:, 3]) / 2
    if plane is None:
        return centres, np.arctan2(top[:, 1], top[:, 0])
    ahead = centres + 0.01 * top / np.maximum(np.linalg.norm(top, axis=1, keepdims=True), 1e-12)
    uv = plane.to_pixels(np.vstack([centres, ahead])).reshape(2, -1, 2)
    return uv[0], np.arctan2(uv[1, :, 1] - uv[0, :, 1], uv[1, :, 0] - uv[0, :, 0])


def detect_aruco(image: np.ndarray, dictionary: str = "DICT_4X4_50", plane: MarkerPlane | None = None,
                 one_per_id: bool = True) -> list[Detection]:
    """Find the ArUco tags in ``image`` (``aruco`` mode): centre = diagonals' crossing, heading = tag's up edge.

    ``plane``: the calibrated marker plane and the tags' size (``MarkerGeometry.aruco_side``); with it a
    quad whose area on the plane is not a tag's is refused, and centre and heading are found on the plane.
    ``one_per_id``: see ``aruco_corners``.
    """
    corners, ids = aruco_corners(image, dictionary, plane, one_per_id)
    centres, headings = centres_and_headings(corners, plane)
    return [Detection(float(c[0]), float(c[1]), float(a), int(k), float(cv2.contourArea(q.astype(np.float32))))
            for q, k, c, a in zip(corners, ids, centres, headings)]
