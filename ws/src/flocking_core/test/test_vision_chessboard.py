"""The floor homography from chessboards on the floor: rendered boards at known poses, recovered to < 1 mm."""
import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from flocking_core.vision.calibrate import lens_of
from flocking_core.vision.camera import CalibrationError, CameraModel
from flocking_core.vision.chessboard import Board, board_points, find_corners, fit_chessboards, parse_board
from flocking_core.vision.effects import plane_map

SIDE = 6.7
BOARD = Board(9, 6, 0.25)
CORNER_POSES = [(0.6, 0.6, 0.0), (3.8, 0.6, 0.0), (0.6, 4.0, 0.0), (3.8, 4.0, 0.0)]  # four boards fill the arena


def render_board(camera, board, pose, scale=2):
    """Return a grey image of ``board`` lying on a grey floor at ``pose`` (x, y m, yaw rad), seen by ``camera``.

    Square (0, 0), at the origin's outer diagonal, is black; one square of white surrounds the board;
    drawn at ``scale`` x the resolution and averaged down (anti-aliased).
    """
    K = camera.K.copy()
    K[:2] *= scale
    K[:2, 2] += (scale - 1) / 2.0  # pixel centres of the fine image
    fine = replace(camera, width=camera.width * scale, height=camera.height * scale, K=K)
    x, y = plane_map(fine, 0.0)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    bx, by = c * (x - pose[0]) + s * (y - pose[1]), -s * (x - pose[0]) + c * (y - pose[1])
    a, b = np.floor(bx / board.square).astype(int) + 1, np.floor(by / board.square).astype(int) + 1
    on = (a >= 0) & (a <= board.cols) & (b >= 0) & (b <= board.rows)
    white = (a >= -1) & (a <= board.cols + 1) & (b >= -1) & (b <= board.rows + 1)
    image = np.where(white, 230, 90).astype(np.float32)
    image[on & ((a + b) % 2 == 0)] = 25
    return cv2.resize(image, (camera.width, camera.height), interpolation=cv2.INTER_AREA).astype(np.uint8)


def arena_error_mm(cal, camera):
    """Return the largest floor error (mm) of ``cal`` against the camera's truth on a grid over the arena."""
    g = np.linspace(0.0, SIDE, 9)
    world = np.array([(x, y) for x in g for y in g])
    pixels = camera.project(np.column_stack([world, np.zeros(len(world))]))
    return 1000.0 * float(np.max(np.hypot(*(cal.pixels_to_world(pixels) - world).T)))


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, 180.0, 270.0, 30.0])
def test_corners_come_in_board_order_whatever_the_boards_yaw(yaw_deg):
    camera = CameraModel.default()
    yaw = math.radians(yaw_deg)
    half = np.array([BOARD.cols - 1, BOARD.rows - 1]) * BOARD.square / 2.0  # board centred on the arena's
    rotation = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    origin = np.array([3.35, 3.35]) - rotation @ half
    pose = (float(origin[0]), float(origin[1]), yaw)
    corners = find_corners(render_board(camera, BOARD, pose), BOARD)
    truth = camera.project(np.column_stack([board_points(BOARD, pose), np.zeros(54)]))
    assert np.max(np.hypot(*(corners - truth).T)) < 0.6  # a wrong order is a square (35 px) off


def test_four_board_poses_give_the_floor_to_a_millimetre():
    camera = CameraModel.default()
    lens = lens_of(camera.K, camera.dist, camera.width, camera.height)
    views = [(render_board(camera, BOARD, pose), pose) for pose in CORNER_POSES]
    fit = fit_chessboards(views, BOARD, lens)
    assert fit.count("used") == 216 and fit.warnings == () and fit.error_px < 0.3
    assert arena_error_mm(fit.calibration, camera) < 1.0  # measured 0.57 mm at most (0.19 mm RMS)
    assert fit.points[0].label == "board 1 (0,0)" and fit.points[-1].label == "board 4 (8,5)"
    one = fit_chessboards(views[:1], BOARD, lens)
    assert len(one.warnings) == 2 and "cover 2 % of the image" in one.warnings[0]
    assert arena_error_mm(one.calibration, camera) > 10.0  # one board in a corner: extrapolated


def test_rational_polynomial_lens_with_a_chessboard():
    camera = replace(CameraModel.default(), dist=np.array([0.1, 0.01, 0.0005, -0.0003, 0.0, 0.25, 0.02, 0.0]))
    lens = lens_of(camera.K, camera.dist, camera.width, camera.height)
    views = [(render_board(camera, BOARD, pose), pose) for pose in CORNER_POSES]
    assert arena_error_mm(fit_chessboards(views, BOARD, lens).calibration, camera) < 1.5


@pytest.mark.parametrize("text, square, message", [
    ("9x6", 0.0, "square side"), ("8x6", 0.1, "odd and an even"), ("2x5", 0.1, "3..100"), ("9by6", 0.1, "COLSxROWS"),
])
def test_bad_boards(text, square, message):
    with pytest.raises(CalibrationError, match=message):
        parse_board(text, square)


def test_no_board_in_the_image():
    camera = CameraModel.default(width=640, height=360)
    lens = lens_of(camera.K, camera.dist, 640, 360)
    with pytest.raises(CalibrationError, match="floor.png: no chessboard of 9x6 inner corners found"):
        fit_chessboards([(np.full((360, 640), 90, np.uint8), (0.0, 0.0, 0.0))], BOARD, lens, names=["floor.png"])
    with pytest.raises(CalibrationError, match="image is 64x36 px but the lens is 640x360"):
        fit_chessboards([(np.zeros((36, 64), np.uint8), (0.0, 0.0, 0.0))], BOARD, lens)
