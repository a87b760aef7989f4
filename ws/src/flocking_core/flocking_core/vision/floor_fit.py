"""The robust floor homography fit and its report: each point used or rejected, its residuals, the coverage.

Points are pixel (u, v) as seen in the distorted image <-> world floor (x, y) m (REP-103, z = 0). The
fit: RANSAC (``cv2.findHomography``, threshold in pixels, on world -> undistorted pixels) picks the
first inliers, then least squares on the inliers, re-selecting as inliers every point whose image
residual is at most the threshold, until the set is stable. Residuals: ``residual_px`` = the world
point projected into the image minus the measured pixel, ``residual_mm`` = the measured pixel mapped
onto the floor minus the world point.

Coverage rule: the convex hull of the used points, as a fraction of the reference region (the arena
square [0, side]^2 on the floor when its side is known, else the image rectangle, in pixels), must
be at least ``min_coverage`` (default 20 %), and the reference's centre (arena centre, image centre)
must lie inside that hull (otherwise the points lie "all on one side"); fewer than 6 used points
leave too little redundancy to check the fit; more than a quarter of the fitted points rejected
points to a wrong lens model or moved markers (the points that agree may still fit a wrong model
well). Each failed rule is a warning, not an error.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from flocking_core.vision.camera import Calibration, CalibrationError, apply_homography

__all__ = ["FitOptions", "PointResidual", "FloorFit", "fit_floor", "check_points", "USED", "REJECTED", "MISSED"]

USED, REJECTED, MISSED = "used", "rejected", "missed"
MIN_CHECKED_POINTS = 6
MAX_REJECTED_FRACTION = 0.25
MAX_REFITS = 20


@dataclass(frozen=True)
class FitOptions:
    """Outlier threshold (px, image residual), arena side (m, None = unknown) and minimum coverage (0..1)."""

    threshold_px: float = 3.0
    arena: float | None = None
    min_coverage: float = 0.2

    def __post_init__(self) -> None:
        """Refuse a threshold, arena or coverage out of range."""
        if not (math.isfinite(self.threshold_px) and 0.0 < self.threshold_px <= 1000.0):
            raise CalibrationError(f"outlier threshold: {self.threshold_px} px is outside (0, 1000]")
        if self.arena is not None and not (math.isfinite(self.arena) and 0.0 < self.arena <= 1000.0):
            raise CalibrationError(f"arena side: {self.arena} m is outside (0, 1000]")
        if not (math.isfinite(self.min_coverage) and 0.0 <= self.min_coverage <= 1.0):
            raise CalibrationError(f"minimum coverage: {self.min_coverage} is outside [0, 1]")


@dataclass(frozen=True)
class PointResidual:
    """One calibration point: its label, status (used, rejected, missed), pixel, world (m), residuals, why."""

    label: str
    status: str
    pixel: tuple[float, float] | None
    world: tuple[float, float] | None
    residual_px: float = math.nan
    residual_mm: float = math.nan
    note: str = ""

    def as_dict(self) -> dict[str, Any]:
        """Return the point as plain YAML data (None for what is unknown)."""
        def known(value: float) -> float | None:
            return None if math.isnan(value) else round(float(value), 4)
        return {"label": self.label, "status": self.status,
                "pixel": None if self.pixel is None else [round(float(c), 3) for c in self.pixel],
                "world": None if self.world is None else [round(float(c), 4) for c in self.world],
                "residual_px": known(self.residual_px), "residual_mm": known(self.residual_mm), "note": self.note}


@dataclass(frozen=True)
class FloorFit:
    """A fitted floor calibration, its RMS errors over the used points (px, mm) and the per-point report."""

    calibration: Calibration
    error_px: float
    error_mm: float
    points: tuple[PointResidual, ...]
    coverage: float
    coverage_of: str
    options: FitOptions
    warnings: tuple[str, ...] = field(default=())

    def count(self, status: str) -> int:
        """Return how many points have ``status``."""
        return sum(p.status == status for p in self.points)

    def report(self, source: str) -> dict[str, Any]:
        """Return the report as plain data (the calibration file's ``calibration_report``)."""
        return {"source": source, "outlier_threshold_px": self.options.threshold_px,
                "used": self.count(USED), "rejected": self.count(REJECTED), "missed": self.count(MISSED),
                "rms_px": round(self.error_px, 4), "rms_mm": round(self.error_mm, 4),
                "coverage": {"fraction": round(self.coverage, 4), "of": self.coverage_of,
                             "min_coverage": self.options.min_coverage},
                "warnings": list(self.warnings), "points": [p.as_dict() for p in self.points]}

    def table(self) -> str:
        """Return the per-point table as text: label, status, pixel, world, residuals, note."""
        def cell(value: float | None, digits: int) -> str:
            return "-" if value is None or math.isnan(value) else f"{value:.{digits}f}"
        rows = [f"{'point':<20} {'status':<8} {'u px':>8} {'v px':>8} {'x m':>8} {'y m':>8} {'res px':>7} "
                f"{'res mm':>7}  note"]
        for p in self.points:
            u, v = p.pixel if p.pixel is not None else (None, None)
            x, y = p.world if p.world is not None else (None, None)
            rows.append(f"{p.label:<20} {p.status:<8} {cell(u, 1):>8} {cell(v, 1):>8} {cell(x, 3):>8} "
                        f"{cell(y, 3):>8} {cell(p.residual_px, 2):>7} {cell(p.residual_mm, 1):>7}  {p.note}".rstrip())
        return "\n".join(rows)


def check_points(pixel_points: np.ndarray, world_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the point sets as float (N, 2) arrays; CalibrationError if too few, unequal or degenerate."""
    pix = np.asarray(pixel_points, dtype=np.float64)
    world = np.asarray(world_points, dtype=np.float64)
    if pix.ndim != 2 or pix.shape[1] != 2 or world.ndim != 2 or world.shape[1] != 2:
        raise CalibrationError(f"calibration points must be (N, 2) arrays, got {pix.shape} and {world.shape}")
    if len(pix) != len(world):
        raise CalibrationError(f"{len(pix)} pixel points but {len(world)} world points")
    if len(pix) < 4:
        raise CalibrationError(f"a floor homography needs at least 4 points, got {len(pix)}")
    if not (np.all(np.isfinite(pix)) and np.all(np.isfinite(world))):
        raise CalibrationError("calibration points must be finite numbers")
    for name, pts, unit in (("world", world, 1e-3), ("pixel", pix, 0.5)):
        centred = pts - pts.mean(axis=0)
        spread = np.linalg.svd(centred, compute_uv=False)
        if spread[-1] / math.sqrt(len(pts)) < unit:
            raise CalibrationError(f"degenerate {name} points: they (nearly) lie on one line or one point")
    return pix, world


def _least_squares(lens: Calibration, und: np.ndarray, world: np.ndarray) -> Calibration:
    """Return the calibration of the least-squares homography undistorted px -> world m over all given points."""
    H, _ = cv2.findHomography(und, world, 0)
    if H is None or not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-15:
        raise CalibrationError("cv2.findHomography found no floor homography for these points (degenerate?)")
    return Calibration(lens.width, lens.height, lens.K, lens.dist, H / H[2, 2], lens.name)


def _residuals(cal: Calibration, pix: np.ndarray, und: np.ndarray, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return each point's image residual (px) and floor residual (mm) under ``cal``."""
    px = np.hypot(*(cal.world_to_pixels(world) - pix).T)
    mm = 1000.0 * np.hypot(*(apply_homography(cal.H, und) - world).T)
    return px, mm


def _robust(lens: Calibration, pix: np.ndarray, und: np.ndarray, world: np.ndarray, allowed: np.ndarray,
            threshold: float) -> tuple[Calibration, np.ndarray]:
    """Return the fit on the inliers among ``allowed`` points and the inlier mask (RANSAC, then refits)."""
    candidates = np.flatnonzero(allowed)
    check_points(pix[candidates], world[candidates])
    inliers = allowed.copy()
    H, mask = cv2.findHomography(world[candidates], und[candidates], cv2.RANSAC, threshold, maxIters=5000,
                                 confidence=0.9999)
    if H is not None and mask is not None and int(mask.sum()) >= 4:
        inliers[candidates] = mask.ravel().astype(bool)
    for _ in range(MAX_REFITS):
        if inliers.sum() < 4:
            raise CalibrationError(f"only {int(inliers.sum())} of {len(candidates)} points agree within "
                                   f"{threshold:g} px; a floor homography needs 4 (raise the outlier threshold?)")
        check_points(pix[inliers], world[inliers])
        cal = _least_squares(lens, und[inliers], world[inliers])
        agree = allowed & (_residuals(cal, pix, und, world)[0] <= threshold)
        if np.array_equal(agree, inliers):
            break
        inliers = agree
    return cal, inliers


def _coverage(fit_pixels: np.ndarray, fit_world: np.ndarray, lens: Calibration,
              arena: float | None) -> tuple[float, bool, str, str]:
    """Return (hull fraction of the reference, reference centre inside the hull, reference name, centre name)."""
    if arena is not None:
        points, side = fit_world, (arena, arena)
        name, centre_name = f"the {arena:g} m arena", f"the arena centre ({arena / 2:g}, {arena / 2:g}) m"
    else:
        points, side = fit_pixels, (float(lens.width), float(lens.height))
        name, centre_name = "the image", "the image centre"
    region = np.array([[0.0, 0.0], [side[0], 0.0], [side[0], side[1]], [0.0, side[1]]], np.float32)
    hull = cv2.convexHull(points.astype(np.float32))
    area, _ = cv2.intersectConvexConvex(hull, region)
    centre = (side[0] / 2.0, side[1] / 2.0)
    inside = len(hull) >= 3 and cv2.pointPolygonTest(hull, centre, False) >= 0
    return float(area) / (side[0] * side[1]), bool(inside), name, centre_name


def _warnings(used: int, fitted: int, coverage: float, inside: bool, name: str, centre: str,
              options: FitOptions) -> list[str]:
    """Return the coverage rule's warnings (module doc); ``fitted`` points were candidates, ``used`` agreed."""
    out = []
    if coverage < options.min_coverage:
        out.append(f"the {used} used points cover {100 * coverage:.0f} % of {name} (their convex hull), below the "
                   f"minimum {100 * options.min_coverage:.0f} %: the homography is extrapolated elsewhere; spread "
                   "the markers over the whole floor")
    if not inside:
        out.append(f"the used points lie all on one side: {centre} is outside their convex hull")
    if used < MIN_CHECKED_POINTS:
        out.append(f"only {used} points used: too few to check the fit (the residuals understate its error); "
                   f"use {MIN_CHECKED_POINTS} or more")
    if fitted - used > MAX_REJECTED_FRACTION * fitted:
        out.append(f"{fitted - used} of {fitted} points rejected as outliers: a wrong lens model (camera_info) or "
                   "markers not where the target says? the points that agree may fit a wrong model well")
    return out


def fit_floor(pixel_points: np.ndarray, world_points: np.ndarray, lens: Calibration, labels: list[str],
              options: FitOptions = FitOptions(), excluded: dict[int, str] | None = None,
              extra: tuple[PointResidual, ...] = ()) -> FloorFit:
    """Fit the floor homography of ``lens`` (its K, dist, size; its H is ignored) robustly; return the report.

    ``excluded`` maps point indices to the reason they may not be used (e.g. a duplicate id): they are
    reported as rejected with their residuals under the final fit. ``extra`` rows (points missed, or
    found without a world position) are appended to the report as given.
    """
    pix, world = check_points(pixel_points, world_points)
    allowed = np.ones(len(pix), dtype=bool)
    for index in (excluded or {}):
        allowed[index] = False
    und = lens.undistort(pix)
    cal, inliers = _robust(lens, pix, und, world, allowed, options.threshold_px)
    px, mm = _residuals(cal, pix, und, world)
    rows = []
    for k, label in enumerate(labels):
        note = (excluded or {}).get(k, "" if inliers[k] else f"residual above {options.threshold_px:g} px")
        rows.append(PointResidual(label, USED if inliers[k] else REJECTED, (pix[k, 0], pix[k, 1]),
                                  (world[k, 0], world[k, 1]), float(px[k]), float(mm[k]), note))
    coverage, inside, name, centre = _coverage(pix[inliers], world[inliers], lens, options.arena)
    used = int(inliers.sum())
    return FloorFit(cal, float(np.sqrt(np.mean(px[inliers] ** 2))), float(np.sqrt(np.mean(mm[inliers] ** 2))),
                    tuple(rows) + tuple(extra), coverage, name, options,
                    tuple(_warnings(used, int(allowed.sum()), coverage, inside, name, centre, options)))
