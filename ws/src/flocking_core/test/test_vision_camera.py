"""Camera model and floor calibration: projection, floor round trip, calibration YAML."""
from __future__ import annotations

from dataclasses import replace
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


RATIONAL = np.array([0.1, 0.01, 0.0005, -0.0003, 0.0, 0.25, 0.02, 0.0])  # k1 k2 p1 p2 k3 k4 k5 k6


def test_rational_polynomial_lens_end_to_end(tmp_path: Path) -> None:
    """An 8-coefficient lens projects as OpenCV does, round-trips the floor and its YAML keeps the model."""
    camera = replace(CameraModel.default(), dist=RATIONAL)
    pts = _floor_points()
    expected, _ = cv2.projectPoints(pts, camera.rvec, camera.tvec, camera.K, RATIONAL)
    np.testing.assert_allclose(camera.project(pts), expected.reshape(-1, 2), atol=1e-9)
    plumb, _ = cv2.projectPoints(pts, camera.rvec, camera.tvec, camera.K, RATIONAL[:5])
    assert np.max(np.abs(expected - plumb)) > 20.0  # k4..k6 matter: tens of pixels at the arena's corners
    cal = Calibration.from_camera(camera)
    assert cal.distortion_model == "rational_polynomial"
    assert np.max(np.hypot(*(cal.pixels_to_world(camera.project(pts)) - pts[:, :2]).T)) < 1e-3
    path = tmp_path / "cal.yaml"
    save_calibration(cal, path)
    data = yaml.safe_load(path.read_text())
    assert data["distortion_model"] == "rational_polynomial" and data["distortion_coefficients"]["cols"] == 8
    np.testing.assert_allclose(load_calibration(path).dist, RATIONAL, rtol=1e-12)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d.update(distortion_model="equidistant"), "'equidistant' is not supported; supported: plumb_bob"),
    (lambda d: d.update(distortion_model="rational_polynomial"), "distortion_coefficients: expected rows: 1, cols: 8"),
])
def test_unsupported_lens_models_are_named(tmp_path: Path, edit: object, message: str) -> None:
    """Refuse a lens model we do not support, or a coefficient count that does not match the model."""
    path = tmp_path / "bad.yaml"
    save_calibration(Calibration.from_camera(CameraModel.default()), path)
    data = yaml.safe_load(path.read_text())
    edit(data)  # type: ignore[operator]
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(CalibrationError, match=message):
        load_calibration(path)


def test_distortion_vectors_of_other_lengths_are_refused() -> None:
    """A CameraModel or Calibration takes 5 or 8 coefficients only."""
    camera = CameraModel.default()
    with pytest.raises(CalibrationError, match="4 distortion coefficients; supported: plumb_bob"):
        replace(camera, dist=np.zeros(4))
    with pytest.raises(CalibrationError, match="14 distortion coefficients"):
        replace(Calibration.from_camera(camera), dist=np.zeros(14))
    assert replace(camera, dist=np.zeros((1, 8))).dist.shape == (8,)
