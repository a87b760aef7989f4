"""The robust floor fit: outliers rejected and reported, residuals per point, the coverage warnings."""
import math
from dataclasses import replace

import numpy as np
import pytest

from flocking_core.vision.calibrate import fit_points, lens_of
from flocking_core.vision.camera import Calibration, CalibrationError, CameraModel
from flocking_core.vision.floor_fit import MISSED, REJECTED, USED, FitOptions, PointResidual, fit_floor

SIDE = 6.7


def scene(n=6, low=0.2, high=SIDE - 0.2, noise=0.0, seed=3):
    """Return the default camera, its lens-only calibration, world points on an n x n grid and their pixels."""
    camera = CameraModel.default()
    g = np.linspace(low, high, n)
    world = np.array([(x, y) for x in g for y in g])
    pixels = camera.project(np.column_stack([world, np.zeros(len(world))]))
    pixels += np.random.default_rng(seed).normal(0.0, noise, pixels.shape)
    return camera, lens_of(camera.K, camera.dist, camera.width, camera.height), world, pixels


def probe_error_mm(cal, camera):
    """Return the largest floor error (mm) of ``cal`` against the camera's truth over the arena."""
    g = np.linspace(0.0, SIDE, 9)
    world = np.array([(x, y) for x in g for y in g])
    pixels = camera.project(np.column_stack([world, np.zeros(len(world))]))
    return 1000.0 * float(np.max(np.hypot(*(cal.pixels_to_world(pixels) - world).T)))


def test_gross_outliers_are_rejected_and_listed():
    camera, lens, world, pixels = scene(noise=0.3)
    bad = [4, 17, 30]
    pixels[bad] += [[40.0, -25.0], [-8.0, 6.0], [0.0, 120.0]]  # a misread, a 10 px slip, a wrong marker
    fit = fit_points(pixels, world, lens)
    statuses = [p.status for p in fit.points]
    assert [k for k, s in enumerate(statuses) if s == REJECTED] == bad and fit.count(USED) == 33
    assert all(fit.points[k].residual_px > 3.0 and "above 3 px" in fit.points[k].note for k in bad)
    assert max(p.residual_px for p in fit.points if p.status == USED) < 1.5
    assert 0.2 < fit.error_px < 0.5 and probe_error_mm(fit.calibration, camera) < 5.0
    assert fit.points[4].label == "point 4" and fit.points[4].world == tuple(world[4])
    assert fit.warnings == ()
    plain = fit_points(pixels, world, lens, FitOptions(threshold_px=500.0))  # no rejection: least squares
    assert plain.count(REJECTED) == 0 and probe_error_mm(plain.calibration, camera) > 20.0


def test_report_and_table_list_every_point():
    camera, lens, world, pixels = scene(n=4)
    extra = (PointResidual("marker 9", MISSED, None, (1.0, 2.0), note="not found in the image"),)
    fit = fit_floor(pixels, world, lens, [f"p{k}" for k in range(16)], FitOptions(), {3: "duplicate"}, extra)
    assert fit.points[3].status == REJECTED and fit.points[3].note == "duplicate" and fit.points[3].residual_px < 1e-3
    report = fit.report("test")
    assert (report["used"], report["rejected"], report["missed"]) == (15, 1, 1) and report["source"] == "test"
    assert report["points"][-1] == {"label": "marker 9", "status": "missed", "pixel": None, "world": [1.0, 2.0],
                                    "residual_px": None, "residual_mm": None, "note": "not found in the image"}
    lines = fit.table().splitlines()
    assert len(lines) == 18 and lines[0].split()[:3] == ["point", "status", "u"]
    assert lines[-1].split()[:2] == ["marker", "9"] and lines[-1].count(" - ") >= 2


def test_coverage_warnings():
    camera, lens, world, pixels = scene(n=4, low=0.3, high=2.0)  # one corner of the arena
    fit = fit_points(pixels, world, lens, FitOptions(arena=SIDE))
    assert fit.coverage == pytest.approx(1.7 ** 2 / SIDE ** 2, rel=1e-3) and fit.coverage_of == "the 6.7 m arena"
    assert len(fit.warnings) == 2 and "cover 6 % of the 6.7 m arena" in fit.warnings[0]
    assert "all on one side: the arena centre (3.35, 3.35) m is outside" in fit.warnings[1]
    on_image = fit_points(pixels, world, lens)
    assert on_image.coverage_of == "the image" and "image centre" in on_image.warnings[1]
    _, _, all_world, all_pixels = scene()
    wide = fit_points(all_pixels, all_world, lens, FitOptions(arena=SIDE))
    assert wide.warnings == () and wide.coverage == pytest.approx(6.3 ** 2 / SIDE ** 2, rel=1e-3)
    few = fit_points(pixels[[0, 3, 12, 15, 5]], world[[0, 3, 12, 15, 5]], lens, FitOptions(min_coverage=0.0))
    assert any("only 5 points used" in w for w in few.warnings)


def test_many_rejections_warn():
    camera, lens, world, pixels = scene()
    shifted = pixels.copy()
    shifted[:12] += 30.0
    fit = fit_points(shifted, world, lens)
    assert fit.count(REJECTED) == 12 and any("12 of 36 points rejected" in w for w in fit.warnings)
    noisy = fit_points(pixels + np.random.default_rng(1).normal(0, 2.0, pixels.shape), world, lens,
                       FitOptions(threshold_px=0.001))  # any 4 points agree exactly: nothing more
    assert noisy.count(USED) == 4 and any("only 4 points used" in w for w in noisy.warnings)


@pytest.mark.parametrize("options, message", [
    (dict(threshold_px=0.0), "outlier threshold"), (dict(threshold_px=math.nan), "outlier threshold"),
    (dict(arena=-1.0), "arena side"), (dict(min_coverage=1.5), "minimum coverage"),
])
def test_bad_options(options, message):
    with pytest.raises(CalibrationError, match=message):
        FitOptions(**options)


def test_rational_polynomial_points_are_fitted_with_their_lens():
    camera = replace(CameraModel.default(), dist=np.array([0.1, 0.01, 0.0005, -0.0003, 0.0, 0.25, 0.02, 0.0]))
    truth = Calibration.from_camera(camera)
    world = scene()[2]
    pixels = camera.project(np.column_stack([world, np.zeros(len(world))]))
    fit = fit_points(pixels, world, truth)
    assert fit.error_px < 1e-4 and np.allclose(fit.calibration.H / fit.calibration.H[2, 2], truth.H, atol=1e-9)
    assert fit.calibration.distortion_model == "rational_polynomial"
    wrong = fit_points(pixels, world, lens_of(camera.K, camera.dist[:5], camera.width, camera.height))
    assert wrong.count(REJECTED) > 9 and any("wrong lens model" in w for w in wrong.warnings)
