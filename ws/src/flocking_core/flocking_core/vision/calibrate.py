"""Floor calibration: the homography from undistorted pixels to world floor metres, and its error.

From listed floor points (pixel (u, v) <-> world (x, y) m, at least four, not all on one line) or
from an image of ArUco markers lying flat at known floor positions (a target file). The camera's
intrinsics ``K`` and distortion ``dist`` come from a lens calibration (a ROS camera_info file); this
module fits only the floor plane, robustly (``floor_fit``: outliers rejected, every point reported).
Reprojection errors are RMS over the points used: pixels (world points projected back into the
image) and millimetres (image points mapped onto the floor).

Target file (YAML)::

    dictionary: DICT_4X4_50      # optional, the default
    markers:                     # each marker flat on the floor, its top edge towards world +y
      - {id: 0, x: 0.5, y: 0.5, size: 0.16}      # centre (m), side (m); optional yaw (deg, CCW)

Points file (YAML)::

    points:
      - {pixel: [412.0, 233.5], world: [0.0, 0.0]}
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from flocking_core.checks import ModelError, mapping, number, point, read_yaml, require
from flocking_core.vision.camera import Calibration, CalibrationError
from flocking_core.vision.detect import detect_aruco
from flocking_core.vision.floor_fit import MISSED, REJECTED, FitOptions, FloorFit, PointResidual, fit_floor

__all__ = ["TargetMarker", "CalibrationTarget", "calibrate_from_points", "calibrate_from_image", "fit_points",
           "fit_image", "lens_of", "load_target", "save_target", "load_points"]


@dataclass(frozen=True)
class TargetMarker:
    """An ArUco marker flat on the floor: id, centre (x, y) m, side m, yaw rad CCW (0 = top edge to +y).

    Only the centre enters the calibration; size and yaw describe the target for whoever prints it.
    """

    marker_id: int
    x: float
    y: float
    size: float
    yaw: float = 0.0


@dataclass(frozen=True)
class CalibrationTarget:
    """A set of floor markers of one ArUco dictionary."""

    markers: tuple[TargetMarker, ...]
    dictionary: str = "DICT_4X4_50"


def calibrate_from_points(pixel_points: np.ndarray, world_points: np.ndarray, K: np.ndarray, dist: np.ndarray,
                          width: int, height: int, name: str = "overhead") -> tuple[Calibration, float, float]:
    """Fit the floor homography to pixel (N, 2) <-> world (N, 2) m points; return (calibration, RMS px, RMS mm).

    ``pixel_points`` are as seen in the (distorted) image; they are undistorted with ``K``, ``dist``
    (5 or 8 coefficients). The fit is robust (``fit_points``, default options); the RMS errors cover
    the points used. CalibrationError if N < 4, the points are degenerate or fewer than 4 agree.
    """
    fit = fit_points(pixel_points, world_points, lens_of(K, dist, width, height, name))
    return fit.calibration, fit.error_px, fit.error_mm


def lens_of(K: np.ndarray, dist: np.ndarray, width: int, height: int, name: str = "overhead") -> Calibration:
    """Return a lens-only Calibration (identity floor homography) of ``K``, ``dist`` and the image size (px)."""
    return Calibration(int(width), int(height), np.asarray(K, dtype=np.float64), np.asarray(dist, dtype=np.float64),
                       np.eye(3), name)


def fit_points(pixel_points: np.ndarray, world_points: np.ndarray, lens: Calibration,
               options: FitOptions = FitOptions()) -> FloorFit:
    """Fit the floor homography to listed points (labelled "point 0", "point 1", ...); see ``floor_fit``."""
    labels = [f"point {k}" for k in range(len(np.asarray(pixel_points).reshape(-1, 2)))]
    return fit_floor(pixel_points, world_points, lens, labels, options)


def calibrate_from_image(image: np.ndarray, target: CalibrationTarget, K: np.ndarray, dist: np.ndarray,
                         name: str = "overhead") -> tuple[Calibration, float, float]:
    """Calibrate from an image of the target's markers; return (calibration, RMS px, RMS mm) (``fit_image``)."""
    fit = fit_image(image, target, lens_of(K, dist, image.shape[1], image.shape[0], name))
    return fit.calibration, fit.error_px, fit.error_mm


def _marker_number(row: PointResidual) -> int:
    """Return the id of a "marker <id>" row (the report's order)."""
    return int(row.label.split()[-1])


def fit_image(image: np.ndarray, target: CalibrationTarget, lens: Calibration,
              options: FitOptions = FitOptions()) -> FloorFit:
    """Calibrate from an image of the target's markers; the report lists every target marker and every tag seen.

    The calibration points are the markers' centres (where the tag's diagonals cross), not their
    corners: ArUco corners sit about 0.3-0.8 px inside the true tag outline (on the black border), a
    bias that cancels in the centre. A target marker not found is "missed"; a tag whose id is not in
    the target, or an id seen more than once (both copies), is "rejected", and so is a marker whose
    residual is above the threshold. CalibrationError if fewer than 4 target markers can be used.
    """
    centres = {m.marker_id: (m.x, m.y) for m in target.markers}
    seen: dict[int, list[tuple[float, float]]] = {}
    for d in detect_aruco(image, target.dictionary, one_per_id=False):
        seen.setdefault(d.marker_id, []).append((d.u, d.v))
    pix: list[tuple[float, float]] = []
    world: list[tuple[float, float]] = []
    labels: list[str] = []
    excluded: dict[int, str] = {}
    extra: list[PointResidual] = []
    for marker_id, spots in seen.items():
        for u, v in spots:
            if marker_id not in centres:
                extra.append(PointResidual(f"marker {marker_id}", REJECTED, (u, v), None, note="id not in the target"))
                continue
            if len(spots) > 1:
                excluded[len(pix)] = f"id seen {len(spots)} times in the image"
            pix.append((u, v))
            world.append(centres[marker_id])
            labels.append(f"marker {marker_id}")
    extra += [PointResidual(f"marker {m.marker_id}", MISSED, None, (m.x, m.y), note="not found in the image")
              for m in target.markers if m.marker_id not in seen]
    usable = len(pix) - len(excluded)
    if usable < 4:
        raise CalibrationError(f"only {usable} of the target's {len(centres)} markers ({target.dictionary}) "
                               "found in the image (once each); a floor homography needs at least 4")
    fit = fit_floor(np.array(pix), np.array(world), lens, labels, options, excluded, tuple(extra))
    return replace(fit, points=tuple(sorted(fit.points, key=_marker_number)))


def _marker(item: Any, where: str) -> TargetMarker:
    """Read one target marker mapping."""
    data = mapping(item, where)
    marker_id = require(data, "id", where)
    if isinstance(marker_id, bool) or not isinstance(marker_id, int) or marker_id < 0:
        raise CalibrationError(f"{where}: id: expected a non-negative integer, got {marker_id!r}")
    return TargetMarker(marker_id, number(require(data, "x", where), f"{where}: x"),
                        number(require(data, "y", where), f"{where}: y"),
                        number(require(data, "size", where), f"{where}: size", 1e-3, 10.0),
                        math.radians(number(data.get("yaw", 0.0), f"{where}: yaw")))


def load_target(path: str | Path) -> CalibrationTarget:
    """Read a target YAML file (see the module docstring); CalibrationError naming the file and field."""
    where = str(path)
    try:
        data = mapping(read_yaml(Path(path)), where)
        items = require(data, "markers", where)
        if not isinstance(items, list) or not items:
            raise CalibrationError(f"{where}: markers: expected a non-empty list")
        markers = tuple(_marker(item, f"{where}: markers[{i}]") for i, item in enumerate(items))
        dictionary = data.get("dictionary", "DICT_4X4_50")
    except CalibrationError:
        raise
    except ModelError as error:
        raise CalibrationError(str(error)) from None
    if len({m.marker_id for m in markers}) != len(markers):
        raise CalibrationError(f"{where}: markers: duplicate ids")
    if not isinstance(dictionary, str) or not hasattr(cv2.aruco, dictionary):
        raise CalibrationError(f"{where}: dictionary: unknown ArUco dictionary {dictionary!r}")
    return CalibrationTarget(markers, dictionary)


def save_target(target: CalibrationTarget, path: str | Path) -> None:
    """Write ``target`` as a target YAML file (``load_target`` reads it back)."""
    markers = [{"id": m.marker_id, "x": round(m.x, 6), "y": round(m.y, 6), "size": round(m.size, 6),
                "yaw": round(math.degrees(m.yaw), 6)} for m in target.markers]
    Path(path).write_text(yaml.safe_dump({"dictionary": target.dictionary, "markers": markers}, sort_keys=False,
                                         default_flow_style=None))


def load_points(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a points YAML file; return pixel (N, 2) and world (N, 2) m arrays."""
    where = str(path)
    try:
        items = require(mapping(read_yaml(Path(path)), where), "points", where)
        if not isinstance(items, list):
            raise CalibrationError(f"{where}: points: expected a list of {{pixel: [u, v], world: [x, y]}}")
        pairs = [mapping(item, f"{where}: points[{i}]") for i, item in enumerate(items)]
        pix = [point(require(p, "pixel", f"{where}: points[{i}]"), f"{where}: points[{i}].pixel")
               for i, p in enumerate(pairs)]
        world = [point(require(p, "world", f"{where}: points[{i}]"), f"{where}: points[{i}].world")
                 for i, p in enumerate(pairs)]
    except CalibrationError:
        raise
    except ModelError as error:
        raise CalibrationError(str(error)) from None
    return np.array(pix, dtype=float).reshape(-1, 2), np.array(world, dtype=float).reshape(-1, 2)
