"""Position markers in overhead images: a bright disc with a heading dot in a dark ring (vision/markers.py).

Every threshold is a field of ``PositionConfig`` (docs/TRACKER.md, "Markers in a lab's light"):

1. Candidates, at half resolution: pixels brighter than the local background (a box mean over
   ``window_px``) both ``contrast_ratio`` times and by ``min_contrast`` grey levels. Light is a factor
   on the floor's and the marker's reflectance alike, so a ratio holds in dim and uneven light.
2. Each candidate at full resolution: its edge is where the grey level crosses ``edge_level`` of the
   way from its surround (25th percentile of its neighbourhood) to its plateau (97th): the same place
   in dim or bright light, and the middle of a symmetric blur.
3. The outline: the blob's convex hull (a dark ring that breaks through the thin rim leaves a notch
   the hull bridges), densified to 1 px steps and pushed out half a pixel (the boundary pixels'
   centres lie half a pixel inside the edge).
4. With a ``MarkerPlane`` (a calibration), the outline is mapped through the undistortion and the
   plane's homography, where the disc is a circle again: its area must be within ``area_tolerance``
   of the disc's and every outline point within ``radius_tolerance`` of its radius (twice that in the
   front 120 degrees, whose edge a blurred ring pulls in). The centre is the circle fitted to the back
   of the outline (the polygon's centroid when there is no heading): no bias from perspective or lens
   under tilt. A half-hidden, clipped or merged marker gives no detection (the track coasts rather
   than take a wrong pose), and blobs of another size or shape (scuffs, tape, an arm) are refused.
   Without a plane, the same in pixels: area in [min_body_px, max_body_px], radii within twice
   ``radius_tolerance`` of the equal-area circle's, the centre the polygon's centroid.
5. Heading: the centroid of the darkness (below ``ring_level``) inside the outline eroded by 1 px is
   the ring's centre, i.e. the heading dot's, whether the dot itself is resolved or not; none below
   ``min_ring_contrast`` (grey levels from surround to plateau: noise would steer it). With a plane
   it must lie ``dot_offset`` (within ``dot_tolerance``) from the centre, else the heading is NaN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

from flocking_core.vision.detect_common import Detection, MarkerPlane, to_gray
from flocking_core.vision.position_config import PositionConfig

__all__ = ["PositionConfig", "detect_position"]

def _candidates(gray: np.ndarray, config: PositionConfig) -> list[np.ndarray]:
    """Return the outer contours (half-resolution px) of the pixels well above the local background."""
    small = cv2.resize(gray, (gray.shape[1] // 2, gray.shape[0] // 2), interpolation=cv2.INTER_AREA)
    small = small.astype(np.float32)
    window = max(3, config.window_px // 2) | 1
    background = cv2.blur(small, (window, window))
    threshold = np.maximum(background * np.float32(config.contrast_ratio), background + np.float32(config.min_contrast))
    mask = cv2.compare(small, threshold, cv2.CMP_GT)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    return list(contours)


def _boxes(contours: list[np.ndarray], shape: tuple[int, ...], config: PositionConfig,
           plane: MarkerPlane | None) -> list[tuple[int, int, int, int, float, float]]:
    """Return full-resolution regions (x, y, w, h, and the candidate's centre u, v) around marker-sized candidates."""
    if not contours:
        return []
    rects = np.array([cv2.boundingRect(c) for c in contours], dtype=np.float64) * 2.0
    areas = np.array([cv2.contourArea(c) + cv2.arcLength(c, True) / 2 + 1 for c in contours]) * 4.0
    if plane is None:
        low, high = np.full(len(areas), config.min_body_px / 3.0), np.full(len(areas), config.max_body_px * 2.0)
    else:
        expected = math.pi * plane.geometry.disc_radius ** 2 / plane.pixel_area(rects[:, :2] + rects[:, 2:] / 2)
        low, high = 0.3 * expected, 3.0 * expected
    boxes = []
    for (x, y, w, h), area, lo, hi in zip(rects, areas, low, high):
        if not lo <= area <= hi:
            continue
        margin = 0.5 * max(w, h) + 3
        x0, y0 = int(max(x - margin, 0)), int(max(y - margin, 0))
        x1, y1 = int(min(x + w + margin, shape[1])), int(min(y + h + margin, shape[0]))
        boxes.append((x0, y0, x1 - x0, y1 - y0, x + 0.5 * w, y + 0.5 * h))
    return boxes


def _densify(polygon: np.ndarray, step: float = 1.0) -> np.ndarray:
    """Return the closed ``polygon`` (k, 2) with points added along its edges every ``step`` or less."""
    edges = np.concatenate([polygon[1:], polygon[:1]]) - polygon
    counts = np.maximum(np.ceil(np.hypot(edges[:, 0], edges[:, 1]) / step).astype(int), 1)
    index = np.repeat(np.arange(len(polygon)), counts)
    t = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)) / np.repeat(counts, counts)
    return polygon[index] + edges[index] * t[:, None]


def _polygon(points: np.ndarray) -> tuple[float, np.ndarray]:
    """Return the area and centroid (2,) of the closed polygon ``points`` (k, 2) (shoelace formulas)."""
    origin = points.mean(axis=0)
    p = points - origin
    q = np.concatenate([p[1:], p[:1]])
    cross = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
    area = 0.5 * float(cross.sum())
    if abs(area) < 1e-12:
        return 0.0, origin
    centroid = np.array([((p[:, 0] + q[:, 0]) * cross).sum(), ((p[:, 1] + q[:, 1]) * cross).sum()]) / (6.0 * area)
    return abs(area), origin + centroid


def _refine(patch: np.ndarray, outline: np.ndarray, centre: np.ndarray, level: float) -> np.ndarray:
    """Move each outline point (k, 2) out along its spoke from ``centre`` to where ``patch`` falls below ``level``.

    The outline's points lie on or just inside the blob (its boundary pixels' centres); the grey level
    is sampled (bilinear) 0-2 px out in half-pixel steps and the first crossing is interpolated. A
    point already below the level (the hull bridging a notch) or without a crossing is pushed out half
    a pixel, the mean distance from a boundary pixel's centre to the edge.
    """
    spoke = outline - centre
    spoke /= np.maximum(np.hypot(spoke[:, 0], spoke[:, 1]), 1e-9)[:, None]
    steps = np.arange(0.0, 2.01, 0.5, dtype=np.float32)
    px = (outline[:, 0, None] + spoke[:, 0, None] * steps).astype(np.float32)
    py = (outline[:, 1, None] + spoke[:, 1, None] * steps).astype(np.float32)
    values = cv2.remap(patch, px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    below = values < level
    first = np.argmax(below, axis=1)
    rows = np.arange(len(first))
    ok = below[rows, first] & (first > 0)
    j = np.maximum(first, 1)
    upper, lower = values[rows, j - 1], values[rows, j]
    t = steps[j - 1] + 0.5 * (upper - level) / np.maximum(upper - lower, 1e-6)
    return outline + spoke * np.where(ok, t, 0.5)[:, None]


def _round(outline: np.ndarray, centre: np.ndarray, radius: float, tolerance: float) -> bool:
    """Whether every outline point (k, 2) lies within ``tolerance`` (a fraction) of ``radius`` from ``centre``."""
    radii = np.hypot(outline[:, 0] - centre[0], outline[:, 1] - centre[1])
    return bool(radii.min() >= (1.0 - tolerance) * radius and radii.max() <= (1.0 + tolerance) * radius)


def _ring(patch: np.ndarray, hull: np.ndarray, level: float, contrast: float, min_px: float) -> np.ndarray | None:
    """Return the darkness centroid (u, v) px (patch frame) inside the hull eroded by 1 px, or None if too little."""
    filled = np.zeros(patch.shape, np.uint8)
    cv2.fillPoly(filled, [np.rint(hull).astype(np.int32)], 1)
    inside = np.asarray(cv2.erode(filled, np.ones((3, 3), np.uint8)))
    dark = np.clip(np.float32(level) - patch, 0.0, None) * inside
    moments = cv2.moments(dark, binaryImage=False)
    if moments["m00"] < min_px * 0.5 * contrast:
        return None
    return np.array([moments["m10"] / moments["m00"], moments["m01"] / moments["m00"]])


def _circle_centre(points: np.ndarray) -> np.ndarray:
    """Return the centre (2,) of the least-squares circle through ``points`` (k, 2) (algebraic fit)."""
    origin = points.mean(axis=0)
    p = points - origin
    A = np.column_stack([2.0 * p, np.ones(len(p))])
    solution = np.linalg.solve(A.T @ A, A.T @ (p ** 2).sum(axis=1))
    return origin + solution[:2]


@dataclass(frozen=True)
class _Blob:
    """A candidate's outline (k, 2) px with sub-pixel edges, its hull, and its levels, in its region's frame."""

    outline: np.ndarray
    hull: np.ndarray
    low: float
    contrast: float
    level: float


def _inside(rect: Sequence[int], shape: tuple[int, ...]) -> bool:
    """Whether the rectangle (x, y, w, h) px stays clear of the border of an image of ``shape``."""
    x, y, w, h = rect
    return x > 0 and y > 0 and x + w < shape[1] and y + h < shape[0]


def _blobs(patch: np.ndarray, config: PositionConfig, centre: tuple[float, float]) -> list[_Blob]:
    """Return the outlines of the blobs of ``patch`` at the edge level (module doc, steps 2-3).

    Every blob clear of the patch's border: markers of packed robots can merge into one candidate at
    half resolution, and each of them is measured here. With none clear of it, the blob at ``centre`` (px).
    """
    values = patch.ravel()
    k25, k97 = int(0.25 * (values.size - 1)), int(0.97 * (values.size - 1))
    ordered = np.partition(values, (k25, k97))
    low, high = float(ordered[k25]), float(ordered[k97])
    contrast = high - low
    if contrast < config.min_contrast:
        return []
    level = low + config.edge_level * contrast
    mask = np.where(patch > level, np.uint8(255), np.uint8(0))
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return []
    clear = [c for c in contours if _inside(cv2.boundingRect(c), patch.shape) and
             cv2.contourArea(c) >= config.min_dot_px]
    bodies = clear or [max(contours, key=lambda c: cv2.pointPolygonTest(c, centre, True))]
    blobs = []
    for body in bodies:
        hull = cv2.convexHull(body).reshape(-1, 2).astype(np.float64)
        if len(hull) >= 3:
            outline = _refine(patch, _densify(hull), _polygon(hull)[1], level)
            blobs.append(_Blob(outline, hull, low, contrast, level))
    return blobs


def _on_plane(blob: _Blob, ring: np.ndarray | None, plane: MarkerPlane, config: PositionConfig,
              origin: np.ndarray) -> tuple[np.ndarray, np.ndarray | None] | None:
    """Return the marker's centre (2,) on the plane (m) and its heading dot (2,) px (None: no heading).

    None if the outline is not the marker's shape on the plane (module doc, step 4). With a heading,
    the centre is the circle fitted to the outline's back (more than 60 degrees from the heading): a
    blurred ring pulls the front edge in, so there the radius tolerance is doubled.
    """
    radius = plane.geometry.disc_radius
    points = blob.outline + origin
    mapped = plane.to_world(points if ring is None else np.vstack([points, ring + origin]))
    world, dot_w = (mapped, None) if ring is None else (mapped[:-1], mapped[-1])
    area, centre_w = _polygon(world)
    if abs(area / (math.pi * radius ** 2) - 1.0) > config.area_tolerance:
        return None
    if dot_w is not None and abs(math.hypot(*(dot_w - centre_w)) / plane.geometry.dot_offset - 1.0) > \
            config.dot_tolerance:
        dot_w = None
    if dot_w is None or ring is None:
        return (centre_w, None) if _round(world, centre_w, radius, config.radius_tolerance) else None
    ahead = (dot_w - centre_w) / max(math.hypot(*(dot_w - centre_w)), 1e-12)
    spokes = world - centre_w
    back = spokes @ ahead < 0.5 * np.hypot(spokes[:, 0], spokes[:, 1])
    if back.sum() < 8 or back.all():
        return None
    centre_w = _circle_centre(world[back])
    if not (_round(world[back], centre_w, radius, config.radius_tolerance) and
            _round(world[~back], centre_w, radius, 2.0 * config.radius_tolerance)):
        return None
    return centre_w, ring + origin


_Measured = tuple[np.ndarray, "np.ndarray | None", float]  # centre (m on the plane, or px), dot px, area px^2


def _measure(gray: np.ndarray, box: tuple[int, int, int, int, float, float], config: PositionConfig,
             plane: MarkerPlane | None) -> list[_Measured]:
    """Measure the markers in the region ``box`` of ``gray`` (module doc, steps 2-5)."""
    x, y, w, h, u, v = box
    patch = cv2.GaussianBlur(gray[y:y + h, x:x + w], (3, 3), 0).astype(np.float32)
    found = (_measure_blob(patch, blob, config, plane, np.array([x, y], dtype=np.float64))
             for blob in _blobs(patch, config, (u - x, v - y)))
    return [m for m in found if m is not None]


def _measure_blob(patch: np.ndarray, blob: _Blob, config: PositionConfig, plane: MarkerPlane | None,
                  origin: np.ndarray) -> _Measured | None:
    """Measure one blob of a region whose top-left pixel is ``origin``; None if it is not a marker."""
    ring = None if blob.contrast < config.min_ring_contrast else \
        _ring(patch, blob.hull, blob.low + config.ring_level * blob.contrast, blob.contrast, config.min_dot_px)
    area_px, centre_px = _polygon(blob.outline)
    if plane is not None:
        measured = _on_plane(blob, ring, plane, config, origin)
        return None if measured is None else (measured[0], measured[1], area_px)
    if not config.min_body_px <= area_px <= config.max_body_px or \
            not _round(blob.outline, centre_px, math.sqrt(area_px / math.pi), 2.0 * config.radius_tolerance):
        return None
    return centre_px + origin, None if ring is None else ring + origin, area_px


def detect_position(image: np.ndarray, config: PositionConfig | None = None,
                    plane: MarkerPlane | None = None) -> list[Detection]:
    """Find the position markers in ``image``: one Detection per marker (marker_id -1), centre (u, v) px.

    With ``plane`` (the calibrated marker plane and the markers' sizes) the centre is the projection of
    the marker's centre, found on the plane, and markers of the wrong size or shape are refused; the
    heading is NaN when the heading dot is not where it belongs. See the module doc.
    """
    config = config or PositionConfig()
    gray = to_gray(image)
    measured = [m for box in _boxes(_candidates(gray, config), gray.shape, config, plane)
                for m in _measure(gray, box, config, plane)]
    if not measured:
        return []
    centres = np.array([m[0] for m in measured])
    if plane is not None:
        centres = plane.to_pixels(centres)
    found = []
    for (u, v), (_, dot, area) in zip(centres, measured):
        heading = math.nan if dot is None else math.atan2(dot[1] - v, dot[0] - u)
        found.append(Detection(float(u), float(v), heading, -1, area))
    return _unique(found)


def _unique(found: list[Detection]) -> list[Detection]:
    """Drop detections of a marker already found (two candidates' regions that hold the same marker)."""
    kept: list[Detection] = []
    for d in found:
        if all(math.hypot(d.u - k.u, d.v - k.v) > 0.5 * math.sqrt(max(k.area_px, d.area_px) / math.pi)
               for k in kept):
            kept.append(d)
    return kept
