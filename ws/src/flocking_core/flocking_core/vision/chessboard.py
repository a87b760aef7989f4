"""The floor homography from chessboards lying flat on the floor at known poses.

A board has ``cols`` x ``rows`` inner corners (OpenCV's pattern size) and squares ``square`` m wide.
Board frame: its origin is the inner corner next to a black corner square, x along the ``cols``
corners, y along the ``rows`` corners, counter-clockwise from x seen from above (z up). One of
``cols``, ``rows`` must be odd and the other even: then exactly one corner fits that description,
so the corner order found in the image is unambiguous (black corner square and handedness; the
camera looks down on the floor and its image is not mirrored). The board's pose is its origin's
world position (x, y) m and the world yaw of its x axis (rad, CCW).

Corners: ``cv2.findChessboardCorners`` then ``cv2.cornerSubPix`` (window 0.4 squares, 2-15 px).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import cv2
import numpy as np

from flocking_core.vision.camera import Calibration, CalibrationError
from flocking_core.vision.floor_fit import FitOptions, FloorFit, fit_floor

__all__ = ["Board", "parse_board", "board_points", "find_corners", "fit_chessboards"]

SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-4)


@dataclass(frozen=True)
class Board:
    """A chessboard: inner corners ``cols`` x ``rows`` (one odd, one even, both >= 3), square side m."""

    cols: int
    rows: int
    square: float

    def __post_init__(self) -> None:
        """Refuse boards OpenCV cannot find or whose corner order would be ambiguous."""
        if min(self.cols, self.rows) < 3 or max(self.cols, self.rows) > 100:
            raise CalibrationError(f"--board {self.cols}x{self.rows}: inner corners must be 3..100 each way")
        if (self.cols + self.rows) % 2 == 0:
            raise CalibrationError(f"--board {self.cols}x{self.rows}: use an odd and an even number of inner corners "
                                   "(e.g. 9x6), so that the board's orientation is unambiguous")
        if not (math.isfinite(self.square) and 0.005 <= self.square <= 2.0):
            raise CalibrationError(f"--square {self.square}: the square side must be in [0.005, 2] m")


def parse_board(text: str, square: float) -> Board:
    """Return the Board of ``"COLSxROWS"`` (inner corners) and ``square`` m; CalibrationError if malformed."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if match is None:
        raise CalibrationError(f"--board {text!r}: expected COLSxROWS inner corners, e.g. 9x6")
    return Board(int(match.group(1)), int(match.group(2)), float(square))


def board_points(board: Board, pose: tuple[float, float, float]) -> np.ndarray:
    """Return the world floor points (cols * rows, 2) m of the inner corners, row by row, for the board's pose."""
    i, j = np.meshgrid(np.arange(board.cols), np.arange(board.rows))
    local = np.column_stack([i.ravel(), j.ravel()]) * board.square
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return local @ np.array([[c, s], [-s, c]]) + np.array(pose[:2])


def _grey_at(grey: np.ndarray, point: np.ndarray) -> float:
    """Return the mean grey level of the 5x5 pixels around ``point`` (u, v)."""
    patch = cv2.getRectSubPix(grey, (5, 5), (float(point[0]), float(point[1])))
    return float(patch.mean())


def find_corners(image: np.ndarray, board: Board, where: str = "image") -> np.ndarray:
    """Return the board's inner corners (cols * rows, 2) px in the board order (module doc); CalibrationError."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH + cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(grey, (board.cols, board.rows), flags=flags)
    if not found or corners is None:
        raise CalibrationError(f"{where}: no chessboard of {board.cols}x{board.rows} inner corners found")
    grid = corners.reshape(board.rows, board.cols, 2)
    spacing = float(np.median(np.hypot(*np.diff(grid, axis=1).reshape(-1, 2).T)))
    win = int(np.clip(0.4 * spacing, 2, 15))
    corners = cv2.cornerSubPix(grey, corners, (win, win), (-1, -1), SUBPIX_CRITERIA)
    grid = corners.reshape(board.rows, board.cols, 2).astype(np.float64)
    ex, ey = grid[0, -1] - grid[0, 0], grid[-1, 0] - grid[0, 0]
    if ex[0] * ey[1] - ex[1] * ey[0] > 0:  # x to y clockwise in the image (v down) = counter-clockwise from above
        grid = grid[::-1]
    first = _grey_at(grey, grid[:2, :2].reshape(-1, 2).mean(axis=0))   # square (1, 1): black in board order
    second = _grey_at(grey, grid[:2, 1:3].reshape(-1, 2).mean(axis=0))  # square (2, 1): white
    if first > second:
        grid = grid[::-1, ::-1]
    return grid.reshape(-1, 2)


def fit_chessboards(views: list[tuple[np.ndarray, tuple[float, float, float]]], board: Board, lens: Calibration,
                    options: FitOptions = FitOptions(), names: list[str] | None = None) -> FloorFit:
    """Fit the floor homography to the corners of one or more board views (image, board pose x, y m, yaw rad).

    Every image must be the lens's size. Points are labelled "board <view> (<i>,<j>)" (1-based view).
    """
    pixels, world, labels = [], [], []
    for k, (image, pose) in enumerate(views):
        where = names[k] if names else f"chessboard image {k + 1}"
        if (image.shape[1], image.shape[0]) != (lens.width, lens.height):
            raise CalibrationError(f"{where}: image is {image.shape[1]}x{image.shape[0]} px but the lens is "
                                   f"{lens.width}x{lens.height}")
        pixels.append(find_corners(image, board, where))
        world.append(board_points(board, pose))
        labels += [f"board {k + 1} ({i},{j})" for j in range(board.rows) for i in range(board.cols)]
    if not views:
        raise CalibrationError("no chessboard image given")
    return fit_floor(np.vstack(pixels), np.vstack(world), lens, labels, options)
