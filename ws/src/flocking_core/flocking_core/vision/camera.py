"""The overhead camera: a pinhole model with OpenCV lens distortion, and its floor calibration.

Frames: world REP-103 (m, z up, the floor is z = 0); image pixels (u, v) = (column, row), origin at
the top-left pixel. ``CameraModel`` is the full 3-D camera (world -> camera pose, OpenCV convention);
``Calibration`` is what a tracker needs: intrinsics, distortion and the floor homography from
undistorted pixels to world floor metres. A calibration file uses the ROS ``camera_info`` YAML
layout plus a ``floor_homography`` key.

Lens models (``DISTORTION_MODELS``, the ROS names): ``plumb_bob`` (5 coefficients k1 k2 p1 p2 k3) and
``rational_polynomial`` (8: k1 k2 p1 p2 k3 k4 k5 k6), both as OpenCV's distortion vector; the model
of a ``dist`` is its length. Any other model (equidistant/fisheye, ...) is refused with CalibrationError.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from flocking_core.checks import ModelError, mapping, number, read_yaml, require

# Iterate the undistortion until converged (the default 5 fixed iterations leave errors at the corners).
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-9)
DISTORTION_MODELS = {"plumb_bob": 5, "rational_polynomial": 8}  # ROS name -> number of OpenCV coefficients


class CalibrationError(ModelError):
    """A calibration file or value that is missing, malformed or degenerate."""


def supported_models() -> str:
    """Return the supported lens models as text, e.g. "plumb_bob (5 coefficients), rational_polynomial (8)"."""
    return ", ".join(f"{name} ({n} coefficients)" for name, n in DISTORTION_MODELS.items())


def check_distortion(model: Any, count: int, where: str) -> None:
    """Refuse a lens model that is not supported or whose coefficient count does not match it."""
    if model not in DISTORTION_MODELS:
        raise CalibrationError(f"{where}: distortion_model {model!r} is not supported; supported: {supported_models()}")
    if count != DISTORTION_MODELS[model]:
        raise CalibrationError(f"{where}: distortion_model {model} takes {DISTORTION_MODELS[model]} coefficients, "
                               f"got {count}")


def distortion_vector(dist: Any, where: str = "distortion") -> np.ndarray:
    """Return ``dist`` as a float vector of 5 (plumb_bob) or 8 (rational_polynomial) coefficients."""
    vector = np.asarray(dist, dtype=np.float64).reshape(-1)
    if len(vector) not in DISTORTION_MODELS.values():
        raise CalibrationError(f"{where}: {len(vector)} distortion coefficients; supported: {supported_models()}")
    return vector


def distortion_model(dist: np.ndarray) -> str:
    """Return the ROS name of the lens model of the coefficient vector ``dist`` (by its length)."""
    count = len(np.asarray(dist).reshape(-1))
    return next(name for name, n in DISTORTION_MODELS.items() if n == count)


def _rotation(tilt_deg: float) -> np.ndarray:
    """World -> camera rotation of a camera looking straight down, then tilted about its x axis."""
    down = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # image up = world +y
    a = math.radians(tilt_deg)
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)], [0.0, math.sin(a), math.cos(a)]])
    return tilt @ down


@dataclass(frozen=True)
class CameraModel:
    """A calibrated camera: intrinsics ``K`` (px), ``dist`` (5 or 8 OpenCV coefficients), pose world -> camera."""

    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray
    rvec: np.ndarray
    tvec: np.ndarray
    name: str = "overhead"

    def __post_init__(self) -> None:
        """Keep ``dist`` a flat float vector of a supported lens model (CalibrationError otherwise)."""
        object.__setattr__(self, "dist", distortion_vector(self.dist, f"camera {self.name}"))

    @classmethod
    def default(cls, world_side: float = 6.7, width: int = 1920, height: int = 1080,
                tilt_deg: float = 3.0, mount_height: float = 4.5, margin: float = 0.5,
                k1: float = -0.1) -> CameraModel:
        """Return the lab camera: above the arena centre at ``mount_height`` m, tilted ``tilt_deg``.

        The focal length fits the arena side plus ``margin`` m on each side into the image height.
        """
        f = height * mount_height / (world_side + 2.0 * margin)
        K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
        R = _rotation(tilt_deg)
        centre = np.array([world_side / 2.0, world_side / 2.0, 0.0])
        axis = R[2]  # the optical axis in world coordinates
        position = centre - axis * (mount_height / -axis[2])
        rvec, _ = cv2.Rodrigues(R)
        return cls(width, height, K, np.array([k1, 0.0, 0.0, 0.0, 0.0]), rvec.reshape(3), -R @ position)

    def rotation(self) -> np.ndarray:
        """Return the world -> camera rotation matrix (3, 3)."""
        R, _ = cv2.Rodrigues(np.asarray(self.rvec, dtype=np.float64))
        return np.asarray(R)

    def project(self, points_world: np.ndarray) -> np.ndarray:
        """Project world points (N, 3) m to distorted pixels (N, 2) with ``cv2.projectPoints``."""
        points = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        if len(points) == 0:
            return np.zeros((0, 2))
        uv, _ = cv2.projectPoints(points, self.rvec, self.tvec, self.K, self.dist)
        return np.asarray(uv).reshape(-1, 2)

    def plane_homography(self, z: float = 0.0) -> np.ndarray:
        """Return the homography (3, 3) from world (x, y) on the plane at height ``z`` m to UNDISTORTED pixels."""
        R = self.rotation()
        M = np.column_stack([R[:, 0], R[:, 1], R[:, 2] * z + np.asarray(self.tvec, dtype=np.float64)])
        H = self.K @ M
        return H / H[2, 2]

    def floor_homography(self) -> np.ndarray:
        """Return the homography (3, 3) from UNDISTORTED pixels to world floor (x, y) m (z = 0)."""
        H = np.linalg.inv(self.plane_homography(0.0))
        return H / H[2, 2]


def apply_homography(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map points (N, 2) through the homography ``H`` (3, 3)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    mapped = pts @ H[:, :2].T + H[:, 2]
    return mapped[:, :2] / mapped[:, 2:3]


@dataclass(frozen=True)
class Calibration:
    """A camera's floor calibration: image size (px), ``K``, ``dist``, ``H`` undistorted px -> floor m."""

    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray
    H: np.ndarray
    name: str = "overhead"

    def __post_init__(self) -> None:
        """Keep ``dist`` a flat float vector of a supported lens model (CalibrationError otherwise)."""
        object.__setattr__(self, "dist", distortion_vector(self.dist, f"calibration {self.name}"))

    @property
    def distortion_model(self) -> str:
        """The ROS name of the lens model: plumb_bob or rational_polynomial."""
        return distortion_model(self.dist)

    @classmethod
    def from_camera(cls, camera: CameraModel) -> Calibration:
        """Return the exact calibration of a known (synthetic) camera."""
        return cls(camera.width, camera.height, np.array(camera.K, dtype=np.float64),
                   np.array(camera.dist, dtype=np.float64), camera.floor_homography(), camera.name)

    def undistort(self, uv: np.ndarray) -> np.ndarray:
        """Map distorted pixels (N, 2) to undistorted pixels (N, 2) of the same camera matrix."""
        pts = np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2))
        out = cv2.undistortPoints(pts, self.K, self.dist, P=self.K, criteria=UNDISTORT_CRITERIA)
        return np.asarray(out).reshape(-1, 2)

    def pixels_to_world(self, uv: np.ndarray) -> np.ndarray:
        """Map distorted image pixels (N, 2) to world floor points (N, 2) m."""
        return apply_homography(self.H, self.undistort(uv))

    def world_to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Map world floor points (N, 2) m to distorted image pixels (N, 2)."""
        und = apply_homography(np.linalg.inv(self.H), xy)
        if len(und) == 0:
            return np.zeros((0, 2))
        normalised = np.column_stack([(und - self.K[:2, 2]) / np.diag(self.K)[:2], np.ones(len(und))])
        uv, _ = cv2.projectPoints(normalised, np.zeros(3), np.zeros(3), self.K, self.dist)
        return np.asarray(uv).reshape(-1, 2)


# ---------------------------------------------------------------------------- YAML (ROS camera_info layout)
def _matrix_yaml(matrix: np.ndarray) -> dict[str, Any]:
    """Return a ``{rows, cols, data}`` mapping of a 2-D matrix."""
    m = np.atleast_2d(np.asarray(matrix, dtype=np.float64))
    return {"rows": int(m.shape[0]), "cols": int(m.shape[1]), "data": [float(x) for x in m.ravel()]}


def _matrix(data: dict[str, Any], key: str, rows: int, cols: int, where: str) -> np.ndarray:
    """Read and check the ``{rows, cols, data}`` matrix ``key``; CalibrationError naming the field."""
    field = f"{where}: {key}"
    try:
        block = mapping(require(data, key, where), field)
        if require(block, "rows", field) != rows or require(block, "cols", field) != cols:
            raise CalibrationError(f"{field}: expected rows: {rows}, cols: {cols}, got {block.get('rows')}x"
                                   f"{block.get('cols')}")
        values = require(block, "data", field)
        if not isinstance(values, list) or len(values) != rows * cols:
            raise CalibrationError(f"{field}.data: expected a list of {rows * cols} numbers, got {values!r}")
        return np.array([number(v, f"{field}.data[{i}]") for i, v in enumerate(values)]).reshape(rows, cols)
    except CalibrationError:
        raise
    except ModelError as error:
        raise CalibrationError(str(error)) from None


def _size(data: dict[str, Any], key: str, where: str) -> int:
    """Read a positive integer image size ``key`` (px)."""
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 100_000:
        raise CalibrationError(f"{where}: {key}: expected a positive integer (px), got {value!r}")
    return value


def calibration_from_dict(data: Any, where: str = "<calibration>") -> Calibration:
    """Build a Calibration from a camera_info-layout mapping; CalibrationError naming ``where`` and the field."""
    if not isinstance(data, dict):
        raise CalibrationError(f"{where}: expected a mapping, got {type(data).__name__}")
    width, height = _size(data, "image_width", where), _size(data, "image_height", where)
    model = data.get("distortion_model", "plumb_bob")
    if model not in DISTORTION_MODELS:
        raise CalibrationError(f"{where}: distortion_model: {model!r} is not supported; supported: "
                               f"{supported_models()}")
    K = _matrix(data, "camera_matrix", 3, 3, where)
    if K[0, 0] <= 0 or K[1, 1] <= 0 or K[2, 2] != 1.0 or K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0:
        raise CalibrationError(f"{where}: camera_matrix: not a camera matrix [fx 0 cx; 0 fy cy; 0 0 1]: {K.tolist()}")
    dist = _matrix(data, "distortion_coefficients", 1, DISTORTION_MODELS[model], where).reshape(-1)
    H = _matrix(data, "floor_homography", 3, 3, where)
    if abs(np.linalg.det(H)) < 1e-15 or np.linalg.cond(H) > 1e15:
        raise CalibrationError(f"{where}: floor_homography: singular (degenerate) matrix {H.tolist()}")
    name = data.get("camera_name", "overhead")
    if not isinstance(name, str):
        raise CalibrationError(f"{where}: camera_name: expected a string, got {name!r}")
    return Calibration(width, height, K, dist, H / H[2, 2], name)


def calibration_to_dict(cal: Calibration, errors: tuple[float, float] | None = None,
                        report: dict[str, Any] | None = None) -> dict[str, Any]:
    """Return the camera_info-layout mapping of ``cal``; ``errors`` = (reprojection px, mm) if known.

    ``report`` (the fit's per-point table, warnings) goes under ``calibration_report``, which loading ignores.
    """
    P = np.column_stack([cal.K, np.zeros(3)])
    data: dict[str, Any] = {
        "image_width": int(cal.width), "image_height": int(cal.height), "camera_name": cal.name,
        "camera_matrix": _matrix_yaml(cal.K), "distortion_model": cal.distortion_model,
        "distortion_coefficients": _matrix_yaml(np.asarray(cal.dist).reshape(1, -1)),
        "rectification_matrix": _matrix_yaml(np.eye(3)), "projection_matrix": _matrix_yaml(P),
        "floor_homography": _matrix_yaml(cal.H),
    }
    if errors is not None:
        data["reprojection_error_px"], data["reprojection_error_mm"] = float(errors[0]), float(errors[1])
    if report is not None:
        data["calibration_report"] = report
    return data


def load_calibration(path: str | Path) -> Calibration:
    """Read and validate a calibration YAML file; CalibrationError naming the file and the field."""
    path = Path(path)
    try:
        data = read_yaml(path)
    except ModelError as error:
        raise CalibrationError(str(error)) from None
    return calibration_from_dict(data, str(path))


def save_calibration(cal: Calibration, path: str | Path, errors: tuple[float, float] | None = None,
                     report: dict[str, Any] | None = None) -> None:
    """Write ``cal`` to ``path`` as camera_info-layout YAML (with reprojection errors px, mm and a report if given)."""
    text = yaml.safe_dump(calibration_to_dict(cal, errors, report), sort_keys=False, default_flow_style=None)
    Path(path).write_text(text)
