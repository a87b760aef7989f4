"""Camera model and floor calibration: projection, floor round trip, calibration YAML."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from flocking_core.vision.camera import Calibration, CalibrationError, CameraModel, load_calibration, save_calibration


def _floor_points(n: int = 200, side: float = 6.7) -> np.ndarray:
    """Return seeded random floor points (n, 3) over the arena, corners included."""
    rng = np.random.default_rng(7)
    pts = np.column_stack([rng.uniform(0.0, side, (n, 2)), np.zeros(n)])
    return np.vstack([pts, [[0, 0, 0], [side, 0, 0], [0, side, 0], [side, side, 0]]])


def test_projection_matches_opencv() -> None:
    """Project world points exactly as cv2.projectPoints does, and keep the arena inside the image."""
    camera = CameraModel.default()
    pts = np.vstack([_floor_points(), [[1.0, 2.0, 0.3], [5.0, 1.0, 0.1]]])
    expected, _ = cv2.projectPoints(pts, camera.rvec, camera.tvec, camera.K, camera.dist)
    np.testing.assert_allclose(camera.project(pts), expected.reshape(-1, 2), atol=1e-9)
    uv = camera.project(_floor_points())
    assert (uv[:, 0] > 0).all() and (uv[:, 0] < camera.width).all()
    assert (uv[:, 1] > 0).all() and (uv[:, 1] < camera.height).all()
    centre = camera.project(np.array([[3.35, 3.35, 0.0]]))[0]
    np.testing.assert_allclose(centre, [959.5, 539.5], atol=1e-6)  # the optical axis meets the arena centre


def test_floor_round_trip_below_a_millimetre() -> None:
    """Recover floor points from their distorted pixels through the exact calibration to < 1 mm."""
    camera = CameraModel.default()
    cal = Calibration.from_camera(camera)
    pts = _floor_points()
    back = cal.pixels_to_world(camera.project(pts))
    assert np.max(np.hypot(*(back - pts[:, :2]).T)) < 1e-3
    np.testing.assert_allclose(cal.world_to_pixels(pts[:, :2]), camera.project(pts), atol=1e-6)


def test_calibration_yaml_round_trip(tmp_path: Path) -> None:
    """Save and load a calibration in the camera_info layout without loss."""
    cal = Calibration.from_camera(CameraModel.default(tilt_deg=5.0))
    path = tmp_path / "cal.yaml"
    save_calibration(cal, path, errors=(0.3, 1.2))
    data = yaml.safe_load(path.read_text())
    assert data["distortion_model"] == "plumb_bob" and data["camera_matrix"]["rows"] == 3
    assert data["projection_matrix"]["cols"] == 4 and data["reprojection_error_mm"] == 1.2
    loaded = load_calibration(path)
    assert (loaded.width, loaded.height, loaded.name) == (cal.width, cal.height, cal.name)
    for a, b in ((loaded.K, cal.K), (loaded.dist, cal.dist), (loaded.H, cal.H)):
        np.testing.assert_allclose(a, b, rtol=1e-12)


@pytest.mark.parametrize(("edit", "field"), [
    (lambda d: d.pop("floor_homography"), "floor_homography"),
    (lambda d: d["camera_matrix"].update(data=[1.0, 2.0]), "camera_matrix"),
    (lambda d: d["distortion_coefficients"].update(cols=4), "distortion_coefficients"),
    (lambda d: d.update(image_width=-5), "image_width"),
    (lambda d: d.update(distortion_model="fisheye"), "distortion_model"),
    (lambda d: d["floor_homography"].update(data=[0.0] * 9), "floor_homography"),
    (lambda d: d["camera_matrix"]["data"].__setitem__(0, "wide"), "camera_matrix"),
])
def test_malformed_calibration_rejected(tmp_path: Path, edit: object, field: str) -> None:
    """Reject a malformed calibration file with a message naming the file and the field."""
    path = tmp_path / "bad.yaml"
    save_calibration(Calibration.from_camera(CameraModel.default()), path)
    data = yaml.safe_load(path.read_text())
    edit(data)  # type: ignore[operator]
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(CalibrationError, match=field) as info:
        load_calibration(path)
    assert str(path) in str(info.value)


def test_missing_calibration_file(tmp_path: Path) -> None:
    """Reject a missing file with a ValueError naming it."""
    with pytest.raises(ValueError, match="nope.yaml"):
        load_calibration(tmp_path / "nope.yaml")
