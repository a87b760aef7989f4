"""Floor calibration: a known homography recovered from points and from an image of floor markers."""
import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from flocking_core.ld.robot import load_robot
from flocking_core.vision.calibrate import (
    CalibrationTarget,
    TargetMarker,
    calibrate_from_image,
    calibrate_from_points,
    fit_image,
    lens_of,
    load_points,
    load_target,
)
from flocking_core.vision.camera import Calibration, CalibrationError, CameraModel, apply_homography
from flocking_core.vision.floor_fit import REJECTED, USED, FitOptions
from flocking_core.vision.render import RenderConfig, Renderer
from flocking_core.world.layout import load_world

SIDE = 6.7  # arena side, m
TARGET = CalibrationTarget(tuple(TargetMarker(k, x, y, 0.4) for k, (x, y) in enumerate(
    [(0.6, 0.6), (6.1, 0.6), (6.1, 6.1), (0.6, 6.1), (3.4, 3.4), (2.0, 4.8)])))


def grid(n=6):
    """Return an n x n grid of floor points (n^2, 2) m over the arena."""
    g = np.linspace(0.2, SIDE - 0.2, n)
    return np.array([(x, y) for x in g for y in g])


def normalised(H):
    """Return H scaled so that H[2, 2] = 1."""
    return H / H[2, 2]


def test_known_homography_is_recovered_from_exact_points():
    camera = CameraModel.default()
    truth = Calibration.from_camera(camera)
    world = grid()
    pixels = camera.project(np.column_stack([world, np.zeros(len(world))]))
    cal, error_px, error_mm = calibrate_from_points(pixels, world, camera.K, camera.dist, 1920, 1080)
    assert np.allclose(normalised(cal.H), normalised(truth.H), rtol=1e-6, atol=1e-9)
    assert error_px < 1e-3 and error_mm < 1e-3
    assert (cal.width, cal.height) == (1920, 1080)


def test_pure_homography_with_no_lens_and_noisy_points():
    rng = np.random.default_rng(5)
    H = np.array([[0.004, 0.0002, -1.0], [0.0001, -0.0041, 4.0], [1e-6, 2e-6, 1.0]])
    pixels = rng.uniform(0, 1000, (40, 2))
    world = apply_homography(H, pixels)
    exact, e_px, e_mm = calibrate_from_points(pixels, world, np.diag([800.0, 800.0, 1.0]), np.zeros(5), 1000, 1000)
    assert np.allclose(normalised(exact.H), H, rtol=1e-5, atol=1e-12) and e_px < 1e-4 and e_mm < 1e-4
    noisy, n_px, n_mm = calibrate_from_points(pixels + rng.normal(0, 0.5, pixels.shape), world,
                                              np.diag([800.0, 800.0, 1.0]), np.zeros(5), 1000, 1000)
    assert 0.3 < n_px < 0.8 and 1.0 < n_mm < 4.0  # 0.5 px per axis, about 4 mm per px
    assert np.max(np.hypot(*(noisy.pixels_to_world(pixels) - world).T)) < 0.005


@pytest.mark.parametrize("pixels, world, message", [
    (np.zeros((3, 2)), np.zeros((3, 2)), "at least 4"),
    (np.zeros((4, 3)), np.zeros((4, 2)), r"\(N, 2\)"),
    (np.zeros((5, 2)), np.zeros((4, 2)), "5 pixel points but 4"),
    (np.array([[0, 0], [1, 1], [2, 2], [3, 3.0]]) * 100, np.array([[0, 0], [1, 1], [2, 2], [3, 3.0]]), "degenerate"),
    (np.array([[0, 0], [100, 0], [0, 100], [100, 100.0]]), np.ones((4, 2)), "degenerate world"),
    (np.array([[0, 0], [100, 0], [0, np.nan], [100, 100.0]]), np.eye(4)[:, :2], "finite"),
])
def test_too_few_or_degenerate_points_are_clear_errors(pixels, world, message):
    with pytest.raises(CalibrationError, match=message):
        calibrate_from_points(pixels, world, np.diag([800.0, 800.0, 1.0]), np.zeros(5), 1000, 1000)


def render_target(camera, target=TARGET, res=0.004):
    """Return a grey image of ``target``'s markers on a mid-grey floor, seen through ``camera`` (remap)."""
    n = int(round(SIDE / res))
    top = np.full((n, n), 128, np.uint8)  # the floor seen from above: column = x / res, row = (SIDE - y) / res
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    for m in target.markers:
        side = int(round(m.size / res))
        tile = cv2.aruco.generateImageMarker(dictionary, m.marker_id, side)
        c, r = int(round(m.x / res - side / 2)), int(round((SIDE - m.y) / res - side / 2))
        cv2.rectangle(top, (c - 12, r - 12), (c + side + 12, r + side + 12), 255, -1)
        top[r:r + side, c:c + side] = tile
    cal = Calibration.from_camera(camera)
    v, u = np.mgrid[0:camera.height, 0:camera.width]
    xy = cal.pixels_to_world(np.column_stack([u.ravel(), v.ravel()]).astype(float))
    map_c = (xy[:, 0] / res - 0.5).reshape(u.shape).astype(np.float32)
    map_r = ((SIDE - xy[:, 1]) / res - 0.5).reshape(u.shape).astype(np.float32)
    # blurred first: no aliasing where the camera sees the floor 3-4x smaller
    return cv2.remap(cv2.GaussianBlur(top, (0, 0), 1.5), map_c, map_r, cv2.INTER_LINEAR, borderValue=40)


def test_calibration_from_an_image_of_floor_markers():
    camera = CameraModel.default(width=960, height=540)
    image = render_target(camera)
    cal, error_px, error_mm = calibrate_from_image(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR), TARGET, camera.K,
                                                   camera.dist)
    truth = Calibration.from_camera(camera)
    probe = camera.project(np.column_stack([grid(), np.zeros(36)]))
    assert np.max(np.hypot(*(cal.pixels_to_world(probe) - truth.pixels_to_world(probe)).T)) < 0.004
    assert error_px < 0.3 and error_mm < 4.0  # 1 px is about 14 mm on the floor at 960x540
    with pytest.raises(CalibrationError, match="only 0 of the target's 6 markers"):
        calibrate_from_image(np.zeros((540, 960), np.uint8), TARGET, camera.K, camera.dist)


def test_target_and_points_files(tmp_path):
    good = tmp_path / "target.yaml"
    good.write_text("dictionary: DICT_4X4_50\nmarkers:\n  - {id: 3, x: 1.0, y: 2.0, size: 0.2, yaw: 90}\n")
    target = load_target(good)
    assert target.markers[0] == TargetMarker(3, 1.0, 2.0, 0.2, math.pi / 2)
    for text, message in [("markers: []\n", "non-empty"), ("markers:\n  - {id: 1, x: 0, size: 0.2}\n", "'y'"),
                          ("markers:\n  - {id: -1, x: 0, y: 0, size: 0.2}\n", "id"),
                          ("dictionary: NOPE\nmarkers:\n  - {id: 1, x: 0, y: 0, size: 0.2}\n", "dictionary"),
                          ("markers:\n  - {id: 1, x: 0, y: 0, size: 0.2}\n  - {id: 1, x: 1, y: 0, size: 0.2}\n",
                           "duplicate")]:
        good.write_text(text)
        with pytest.raises(CalibrationError, match=message):
            load_target(good)
    points = tmp_path / "points.yaml"
    points.write_text("points:\n  - {pixel: [1, 2], world: [0.5, 0.25]}\n  - {pixel: [3, 4], world: [1, 1]}\n")
    pix, world = load_points(points)
    assert pix.tolist() == [[1, 2], [3, 4]] and world.tolist() == [[0.5, 0.25], [1, 1]]
    points.write_text("points:\n  - {pixel: [1], world: [0.5, 0.25]}\n")
    with pytest.raises(CalibrationError, match=r"points\[0\]\.pixel"):
        load_points(points)


def test_image_report_lists_used_missed_and_rejected_markers():
    grid3 = [(x, y) for x in (0.8, 3.35, 5.9) for y in (0.8, 3.35, 5.9)]
    drawn = CalibrationTarget(tuple(TargetMarker(k, x, y, 0.4) for k, (x, y) in enumerate(grid3)) + (
        TargetMarker(20, 2.0, 2.0, 0.4), TargetMarker(8, 4.6, 1.6, 0.4)))  # 20: not in the target; 8 twice
    told = [TargetMarker(k, x + (0.3 if k == 4 else 0.0), y, 0.4) for k, (x, y) in enumerate(grid3)]
    target = CalibrationTarget(tuple(told) + (TargetMarker(9, 2.0, 5.0, 0.4),))  # 4 moved by 0.3 m; 9 not there
    camera = CameraModel.default(width=960, height=540)
    image = cv2.cvtColor(render_target(camera, drawn), cv2.COLOR_GRAY2BGR)
    fit = fit_image(image, target, lens_of(camera.K, camera.dist, 960, 540))
    rows = {(p.label, p.status, p.note.split(" (")[0]) for p in fit.points}
    assert [p.label for p in fit.points] == [f"marker {k}" for k in (0, 1, 2, 3, 4, 5, 6, 7, 8, 8, 9, 20)]
    assert {r for r in rows if r[1] != "used"} == {
        ("marker 4", "rejected", "residual above 3 px"), ("marker 8", "rejected", "id seen 2 times in the image"),
        ("marker 9", "missed", "not found in the image"), ("marker 20", "rejected", "id not in the target")}
    moved = next(p for p in fit.points if p.label == "marker 4")
    assert 250.0 < moved.residual_mm < 350.0 and fit.count(USED) == 7 and fit.error_px < 0.5
    truth = Calibration.from_camera(camera)
    probe = camera.project(np.column_stack([grid(), np.zeros(36)]))
    error = np.hypot(*(fit.calibration.pixels_to_world(probe) - truth.pixels_to_world(probe)).T)
    assert np.max(error) < 0.012  # 7 markers at 960x540 (14 mm a pixel): 9 mm at most


def rendered_robot_target(camera):
    """Return an image of 15 robots' ArUco tags (0.16 m, ids 0-14) on obs1 drawn by the Renderer, and the target."""
    g = np.linspace(0.5, SIDE - 0.5, 4)
    spots = [(x, y) for x in g for y in g][:15]
    target = CalibrationTarget(tuple(TargetMarker(k, x, y, 0.16) for k, (x, y) in enumerate(spots)))
    config = RenderConfig(marker_mode="aruco", seed=2, motion_blur=False)
    image = Renderer(load_world("obs1"), load_robot(), camera, config).render(
        np.array([(x, y, math.pi / 2) for x, y in spots]))
    return image, target


def test_rational_polynomial_camera_calibrated_back_from_a_rendered_image():
    camera = replace(CameraModel.default(), dist=np.array([0.1, 0.01, 0.0005, -0.0003, 0.0, 0.25, 0.02, 0.0]))
    image, target = rendered_robot_target(camera)
    g = np.linspace(0.0, SIDE, 8)
    probe_world = np.array([(x, y) for x in g for y in g])
    probe = camera.project(np.column_stack([probe_world, np.zeros(len(probe_world))]))
    fit = fit_image(image, target, lens_of(camera.K, camera.dist, camera.width, camera.height), FitOptions(arena=SIDE))
    error = 1000.0 * np.hypot(*(fit.calibration.pixels_to_world(probe) - probe_world).T)
    assert fit.count(USED) >= 13 and fit.count(REJECTED) == 0 and fit.warnings == ()
    assert np.max(error) < 4.0 and fit.error_px < 0.5  # measured: 2.0 mm at most, 1.0 mm RMS; 0.29 px
    wrong = fit_image(image, target, lens_of(camera.K, camera.dist[:5], camera.width, camera.height))
    error = 1000.0 * np.hypot(*(wrong.calibration.pixels_to_world(probe) - probe_world).T)
    assert np.max(error) > 100.0 and any("wrong lens model" in w for w in wrong.warnings)
