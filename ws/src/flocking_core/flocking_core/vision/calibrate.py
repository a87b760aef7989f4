"""Floor calibration: the homography from undistorted pixels to world floor metres, and its error.

From listed floor points (pixel (u, v) <-> world (x, y) m, at least four, not all on one line) or
from an image of ArUco markers lying flat at known floor positions (a target file). The camera's
intrinsics ``K`` and distortion ``dist`` come from a lens calibration (a ROS camera_info file); this
module fits only the floor plane. Reprojection errors are RMS: pixels (world points projected back
into the image) and millimetres (image points mapped onto the floor).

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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from flocking_core.checks import ModelError, mapping, number, point, read_yaml, require
from flocking_core.vision.camera import Calibration, CalibrationError, apply_homography
from flocking_core.vision.detect import detect_aruco

__all__ = ["TargetMarker", "CalibrationTarget", "calibrate_from_points", "calibrate_from_image",
           "load_target", "load_points"]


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


def _check_points(pixel_points: np.ndarray, world_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


def calibrate_from_points(pixel_points: np.ndarray, world_points: np.ndarray, K: np.ndarray, dist: np.ndarray,
                          width: int, height: int, name: str = "overhead") -> tuple[Calibration, float, float]:
    """Fit the floor homography to pixel (N, 2) <-> world (N, 2) m points; return (calibration, RMS px, RMS mm).

    ``pixel_points`` are as seen in the (distorted) image; they are undistorted with ``K``, ``dist``
    before ``cv2.findHomography`` (least squares over all points). CalibrationError if N < 4 or the
    points are degenerate (collinear, coincident) or the fit fails.
    """
    pix, world = _check_points(pixel_points, world_points)
    lens = Calibration(int(width), int(height), np.asarray(K, dtype=np.float64),
                       np.asarray(dist, dtype=np.float64).reshape(5), np.eye(3), name)
    undistorted = lens.undistort(pix)
    H, _ = cv2.findHomography(undistorted, world, 0)
    if H is None or not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-15:
        raise CalibrationError("cv2.findHomography found no floor homography for these points (degenerate?)")
    cal = Calibration(lens.width, lens.height, lens.K, lens.dist, H / H[2, 2], name)
    error_mm = 1000.0 * float(np.sqrt(np.mean(np.sum((apply_homography(cal.H, undistorted) - world) ** 2, axis=1))))
    error_px = float(np.sqrt(np.mean(np.sum((cal.world_to_pixels(world) - pix) ** 2, axis=1))))
    return cal, error_px, error_mm


def calibrate_from_image(image: np.ndarray, target: CalibrationTarget, K: np.ndarray, dist: np.ndarray,
                         name: str = "overhead") -> tuple[Calibration, float, float]:
    """Calibrate from an image of the target's markers; return (calibration, RMS px, RMS mm).

    The calibration points are the markers' centres (where the tag's diagonals cross), not their
    corners: ArUco corners sit about 0.3-0.8 px inside the true tag outline (on the black border), a
    bias that cancels in the centre. Markers not in the target are ignored; CalibrationError if fewer
    than 4 target markers are seen or they are degenerate.
    """
    centres = {m.marker_id: (m.x, m.y) for m in target.markers}
    seen = [d for d in detect_aruco(image, target.dictionary) if d.marker_id in centres]
    if len(seen) < 4:
        raise CalibrationError(f"only {len(seen)} of the target's {len(centres)} markers ({target.dictionary}) "
                               "found in the image; a floor homography needs at least 4")
    pix = np.array([(d.u, d.v) for d in seen])
    floor = np.array([centres[d.marker_id] for d in seen])
    return calibrate_from_points(pix, floor, K, dist, image.shape[1], image.shape[0], name)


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
