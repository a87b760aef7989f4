"""``flock calibrate`` end to end: from listed points and from an image, and its user errors."""
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from flock_cli.cli import main
from flocking_core.vision.camera import Calibration, CameraModel, calibration_to_dict, load_calibration

HERE = Path(__file__).resolve().parent.parent.parent / "flocking_core" / "test"  # the calibration test helpers
sys.path.insert(0, str(HERE))

from test_vision_calibrate import TARGET, grid, render_target  # type: ignore[import-not-found]  # noqa: E402


def camera_info(tmp_path, camera):
    """Write ``camera``'s lens as a camera_info YAML (no floor homography); return its path."""
    data = calibration_to_dict(Calibration.from_camera(camera))
    del data["floor_homography"]
    path = tmp_path / "cam.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_calibrate_from_points(tmp_path, capsys):
    camera = CameraModel.default()
    world = grid()
    pixels = camera.project(np.column_stack([world, np.zeros(len(world))]))
    points = tmp_path / "points.yaml"
    points.write_text(yaml.safe_dump({"points": [{"pixel": p.tolist(), "world": w.tolist()}
                                                 for p, w in zip(pixels, world)]}))
    out = tmp_path / "cal.yaml"
    assert main(["calibrate", "--points", str(points), "--camera-info", camera_info(tmp_path, camera),
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "36 points" in printed and " px RMS" in printed and " mm RMS" in printed
    cal = load_calibration(out)
    truth = Calibration.from_camera(camera)
    assert np.allclose(cal.H / cal.H[2, 2], truth.H / truth.H[2, 2], rtol=1e-6, atol=1e-9)
    assert yaml.safe_load(out.read_text())["reprojection_error_mm"] < 1e-3


def test_calibrate_from_an_image(tmp_path, capsys):
    camera = CameraModel.default(width=960, height=540)
    image = tmp_path / "target.png"
    cv2.imwrite(str(image), render_target(camera))
    target = tmp_path / "target.yaml"
    target.write_text(yaml.safe_dump({"markers": [{"id": m.marker_id, "x": m.x, "y": m.y, "size": m.size}
                                                  for m in TARGET.markers]}))
    out = tmp_path / "cal.yaml"
    assert main(["calibrate", "--image", str(image), "--target", str(target), "--camera-info",
                 camera_info(tmp_path, camera), "--out", str(out)]) == 0
    assert "reprojection error" in capsys.readouterr().out
    probe = camera.project(np.column_stack([grid(), np.zeros(36)]))
    error = load_calibration(out).pixels_to_world(probe) - Calibration.from_camera(camera).pixels_to_world(probe)
    assert np.max(np.hypot(*error.T)) < 0.006


@pytest.mark.parametrize("case, message", [
    ("few", "at least 4 points"),
    ("no-target", "needs --target"),
    ("missing-image", "cannot read the image"),
    ("bad-info", "camera_matrix"),
])
def test_user_errors_are_one_line_and_status_2(tmp_path, capsys, case, message):
    cam = camera_info(tmp_path, CameraModel.default())
    points = tmp_path / "points.yaml"
    points.write_text("points:\n  - {pixel: [1, 2], world: [0.5, 0.25]}\n")
    target = tmp_path / "target.yaml"
    target.write_text("markers:\n  - {id: 0, x: 1, y: 1, size: 0.2}\n")
    if case == "bad-info":
        Path(cam).write_text("image_width: 1920\nimage_height: 1080\n")
    argv = {"few": ["--points", str(points)], "no-target": ["--image", "x.png"],
            "missing-image": ["--image", str(tmp_path / "none.png"), "--target", str(target)],
            "bad-info": ["--points", str(points)]}[case]
    assert main(["calibrate", *argv, "--camera-info", cam, "--out", str(tmp_path / "cal.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("flock calibrate: error:") and message in err and "\n" not in err
    assert not (tmp_path / "cal.yaml").exists()
