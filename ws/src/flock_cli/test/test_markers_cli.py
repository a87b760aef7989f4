"""``flock markers`` end to end: marker sheets, a floor target sheet whose YAML calibrates, and its user errors."""
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from flock_cli.cli import main
from flocking_core.vision.calibrate import load_target
from flocking_core.vision.camera import Calibration, CameraModel, calibration_to_dict, load_calibration

HERE = Path(__file__).resolve().parent.parent.parent / "flocking_core" / "test"  # the calibration test helpers
sys.path.insert(0, str(HERE))

from test_vision_calibrate import grid, render_target  # type: ignore[import-not-found]  # noqa: E402
from test_vision_sheet import pdf_pages, png_dpi, read_grey  # type: ignore[import-not-found]  # noqa: E402


def camera_info(tmp_path, camera):
    """Write ``camera``'s lens as a camera_info YAML (no floor homography); return its path."""
    data = calibration_to_dict(Calibration.from_camera(camera))
    del data["floor_homography"]
    path = tmp_path / "cam.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_position_sheet_pdf(tmp_path, capsys):
    out = tmp_path / "markers.pdf"
    assert main(["markers", "--mode", "position", "--robots", "4", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "disc 200 mm diameter" in printed and "heading dot 44 mm diameter" in printed
    assert "print at 100 % (actual size, no scaling, no fit to page)" in printed and "100 mm check ruler" in printed
    assert f"wrote {out}: 4 markers on 4 page(s) of A4 (210 x 297 mm)" in printed
    assert len(pdf_pages(out)) == 4


def test_aruco_sheet_png(tmp_path, capsys):
    out = tmp_path / "tags.png"
    argv = ["markers", "--mode", "aruco", "--robots", "2", "--paper", "a3", "--dpi", "100", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "160 mm wide" in printed and "at 100 DPI (written into each PNG)" in printed
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    for k in range(2):
        page = tmp_path / f"tags-{k + 1}.png"
        assert png_dpi(page) == pytest.approx(100.0, abs=0.02)
        assert detector.detectMarkers(read_grey(page))[1].ravel().tolist() == [k]


def test_target_sheet_and_its_yaml_calibrate_the_floor(tmp_path, capsys):
    out = tmp_path / "target.pdf"
    assert main(["markers", "--target", "--grid", "3x3", "--arena", "6.7", "--size", "0.2", "--paper", "a3",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "9 markers on 9 page(s)" in printed and f"wrote {tmp_path / 'target.yaml'}" in printed
    assert len(pdf_pages(out)) == 9
    target = load_target(tmp_path / "target.yaml")
    assert [(m.marker_id, m.x, m.y, m.size) for m in target.markers][:2] == [(0, 0.5, 0.5, 0.2), (1, 3.35, 0.5, 0.2)]
    camera = CameraModel.default()
    image = tmp_path / "floor.png"
    cv2.imwrite(str(image), render_target(camera, target))
    cal = tmp_path / "cal.yaml"
    assert main(["calibrate", "--image", str(image), "--target", str(tmp_path / "target.yaml"), "--camera-info",
                 camera_info(tmp_path, camera), "--arena", "6.7", "--out", str(cal)]) == 0
    assert "9 used, 0 rejected (threshold 3 px), 0 missed" in capsys.readouterr().out
    probe = camera.project(np.column_stack([grid(), np.zeros(36)]))
    error = load_calibration(cal).pixels_to_world(probe) - Calibration.from_camera(camera).pixels_to_world(probe)
    assert np.max(np.hypot(*error.T)) < 0.005


@pytest.mark.parametrize("argv, message", [
    (["--mode", "aruco", "--robots", "3"], "a marker 213.3 mm wide does not fit on A4"),
    (["--mode", "ring"], "--mode 'ring': expected aruco or position"),
    (["--robots", "0"], "--robots 0: expected 1..1000"),
    (["--mode", "aruco", "--robots", "60", "--paper", "a3"], "DICT_4X4_50 has ids 0..49"),
    (["--paper", "a5"], "--paper 'a5': expected one of a4, letter, a3"),
    (["--dpi", "5"], "--dpi 5: expected 50..1200"),
    (["--target", "--grid", "3"], "--grid '3': expected COLSxROWS"),
    (["--target", "--size", "0.3"], "a marker 400.0 mm wide does not fit on A4"),
])
def test_user_errors_are_one_line_and_status_2(tmp_path, capsys, argv, message):
    assert main(["markers", *argv, "--out", str(tmp_path / "m.pdf")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("flock markers: error:") and message in err and "\n" not in err
    assert not (tmp_path / "m.pdf").exists()
    assert main(["markers", "--out", str(tmp_path / "m.txt")]) == 2
    assert "expected a .pdf or .png file name" in capsys.readouterr().err
