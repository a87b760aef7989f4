"""``flock calibrate`` end to end: from listed points and from an image, and its user errors."""
import sys
from dataclasses import replace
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
from test_vision_chessboard import BOARD, CORNER_POSES, render_board  # type: ignore[import-not-found]  # noqa: E402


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
    lines = printed.splitlines()
    assert lines[0].split()[:2] == ["point", "status"] and lines[1].split()[:3] == ["point", "0", "used"]
    assert "36 used, 0 rejected (threshold 3 px), 0 missed" in printed
    cal = load_calibration(out)
    truth = Calibration.from_camera(camera)
    assert np.allclose(cal.H / cal.H[2, 2], truth.H / truth.H[2, 2], rtol=1e-6, atol=1e-9)
    data = yaml.safe_load(out.read_text())
    assert data["reprojection_error_mm"] < 1e-3 and data["calibration_report"]["used"] == 36
    assert data["calibration_report"]["points"][5]["label"] == "point 5"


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
    ("fisheye", "distortion_model: 'equidistant' is not supported; supported: plumb_bob (5 coefficients), "
                "rational_polynomial (8 coefficients)"),
    ("board-alone", "--board, --square and --board-pose go with --chessboard"),
    ("pose-count", "1 --chessboard images but 0 --board-pose"),
    ("bad-pose", "--board-pose '1,2': expected X,Y,YAW"),
    ("threshold", "outlier threshold: -1.0 px"),
])
def test_user_errors_are_one_line_and_status_2(tmp_path, capsys, case, message):
    cam = camera_info(tmp_path, CameraModel.default())
    points = tmp_path / "points.yaml"
    points.write_text("points:\n  - {pixel: [1, 2], world: [0.5, 0.25]}\n")
    target = tmp_path / "target.yaml"
    target.write_text("markers:\n  - {id: 0, x: 1, y: 1, size: 0.2}\n")
    if case == "bad-info":
        Path(cam).write_text("image_width: 1920\nimage_height: 1080\n")
    if case == "fisheye":
        Path(cam).write_text(Path(cam).read_text().replace("plumb_bob", "equidistant"))
    board = ["--board", "9x6", "--square", "0.1"]
    argv = {"few": ["--points", str(points)], "no-target": ["--image", "x.png"],
            "missing-image": ["--image", str(tmp_path / "none.png"), "--target", str(target)],
            "bad-info": ["--points", str(points)], "fisheye": ["--points", str(points)],
            "board-alone": ["--points", str(points), *board],
            "pose-count": ["--chessboard", "x.png", *board],
            "bad-pose": ["--chessboard", "x.png", *board, "--board-pose", "1,2"],
            "threshold": ["--points", str(points), "--threshold", "-1"]}[case]
    assert main(["calibrate", *argv, "--camera-info", cam, "--out", str(tmp_path / "cal.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("flock calibrate: error:") and message in err and "\n" not in err
    assert not (tmp_path / "cal.yaml").exists()


def test_calibrate_from_chessboards(tmp_path, capsys):
    camera = CameraModel.default()
    argv = ["calibrate", "--camera-info", camera_info(tmp_path, camera), "--board", "9x6", "--square", "0.25",
            "--arena", "6.7", "--out", str(tmp_path / "cal.yaml")]
    for k, (x, y, yaw) in enumerate(CORNER_POSES):
        cv2.imwrite(str(tmp_path / f"board{k}.png"), render_board(camera, BOARD, (x, y, yaw)))
        argv += ["--chessboard", str(tmp_path / f"board{k}.png"), "--board-pose", f"{x},{y},{yaw}"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "216 used, 0 rejected" in captured.out and "4 chessboard image(s) (9x6, 0.25 m squares)" in captured.out
    assert captured.err == ""
    probe = camera.project(np.column_stack([grid(), np.zeros(36)]))
    error = load_calibration(tmp_path / "cal.yaml").pixels_to_world(probe) - \
        Calibration.from_camera(camera).pixels_to_world(probe)
    assert np.max(np.hypot(*error.T)) < 0.001
    assert main(argv[:argv.index("--chessboard") + 4]) == 0  # one board in a corner: warned
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all(line.startswith("flock calibrate: warning: ") for line in err)
    assert "of the 6.7 m arena" in err[0] and "arena centre" in err[1]
    report = yaml.safe_load((tmp_path / "cal.yaml").read_text())["calibration_report"]
    assert report["warnings"] == [line.removeprefix("flock calibrate: warning: ") for line in err]


def test_camera_info_messages_carry_the_lens_model():
    from sensor_msgs.msg import CameraInfo

    from flocking_core.vision.camera import CalibrationError
    from flocking_ros.image_io import calibration_from_camera_info, camera_info_msg

    rational = np.array([0.1, 0.01, 0.0005, -0.0003, 0.0, 0.25, 0.02, 0.0])
    cal = Calibration.from_camera(replace(CameraModel.default(), dist=rational))
    msg = camera_info_msg(cal, 0)
    assert msg.distortion_model == "rational_polynomial" and len(msg.d) == 8
    back = calibration_from_camera_info(msg, cal.H)
    assert np.array_equal(back.dist, rational) and back.distortion_model == "rational_polynomial"
    assert camera_info_msg(Calibration.from_camera(CameraModel.default()), 0).distortion_model == "plumb_bob"
    for model, count, message in (("equidistant", 4, "'equidistant' is not supported"),
                                  ("rational_polynomial", 5, "takes 8 coefficients, got 5")):
        msg.distortion_model, msg.d = model, [0.0] * count
        with pytest.raises(CalibrationError, match=message):
            calibration_from_camera_info(msg, cal.H)
    empty = CameraInfo(width=cal.width, height=cal.height, k=cal.K.ravel().tolist())
    assert np.array_equal(calibration_from_camera_info(empty, cal.H).dist, np.zeros(5))
