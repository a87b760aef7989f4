"""``flock calibrate``: the overhead camera's floor calibration, from floor points, a marker image or chessboards.

``register(subparsers)`` adds the sub-command; its handler fits the floor homography robustly
(``flocking_core.vision.floor_fit``: outliers above ``--threshold`` px rejected), prints a table of
every point (used, rejected or missed, with its residuals in px and mm), warns on stderr when the
used points cover too little of the floor, and writes a calibration YAML (ROS camera_info layout plus
``floor_homography`` and a ``calibration_report`` the loader ignores). The lens (``camera_matrix``,
``distortion_model`` plumb_bob or rational_polynomial, ``distortion_coefficients``, image size) comes
from ``--camera-info``, a camera_info YAML as written by the ROS camera calibrator (a
``floor_homography`` in it is ignored). User errors raise ValueError subclasses, which ``flock``
prints as one line with exit status 2.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flock_cli.options import FORMATTER

if TYPE_CHECKING:
    from flocking_core.vision.camera import Calibration
    from flocking_core.vision.floor_fit import FitOptions, FloorFit

__all__ = ["register", "cmd_calibrate"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``flock calibrate`` to a ``flock`` sub-parser set."""
    p = subparsers.add_parser(
        "calibrate", help="compute the overhead camera's floor calibration (homography to world metres)",
        description="Fit the floor homography (undistorted pixels -> world floor x, y in metres) of the overhead "
        "camera from listed floor points (--points), from an image of ArUco markers at known floor positions "
        "(--image with --target) or from images of a chessboard on the floor (--chessboard with --board, --square, "
        "--board-pose), and write a calibration YAML for the tracker. Prints every point's status and residuals "
        "and the RMS reprojection error in pixels and millimetres.", formatter_class=FORMATTER)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--points", metavar="FILE.yaml",
                        help="floor points: 'points: [{pixel: [u, v], world: [x, y]}, ...]' (at least 4)")
    source.add_argument("--image", metavar="IMG", help="an image of the calibration target (needs --target)")
    source.add_argument("--chessboard", metavar="IMG", action="append",
                        help="an image of a chessboard lying on the floor (repeat for several board poses)")
    p.add_argument("--target", metavar="TARGET.yaml",
                   help="the target's markers: 'markers: [{id, x, y, size, yaw}]' (m, deg), 'dictionary'")
    p.add_argument("--board", metavar="COLSxROWS", help="the chessboard's inner corners, e.g. 9x6 (one odd, one even)")
    p.add_argument("--square", type=float, metavar="M", help="the chessboard's square side (m)")
    p.add_argument("--board-pose", action="append", metavar="X,Y,YAW",
                   help="world pose of the board's origin corner: x, y (m), yaw of its x axis (deg CCW); "
                   "one per --chessboard")
    p.add_argument("--camera-info", required=True, metavar="CAM.yaml",
                   help="the lens calibration (ROS camera_info YAML: image size, camera matrix, plumb_bob or "
                   "rational_polynomial)")
    p.add_argument("--threshold", type=float, default=3.0, metavar="PX",
                   help="outlier threshold: a point whose image residual is above it is rejected (px)")
    p.add_argument("--arena", type=float, metavar="SIDE",
                   help="side (m) of the square arena [0, SIDE]^2: coverage is checked on it (default: on the image)")
    p.add_argument("--min-coverage", type=float, default=0.2, metavar="FRACTION",
                   help="warn when the used points' convex hull covers less of the arena (or image)")
    p.add_argument("--out", required=True, metavar="CAL.yaml", help="where to write the calibration")
    p.set_defaults(func=cmd_calibrate)


def _lens(path: str) -> Calibration:
    """Read the lens (a camera_info YAML; any floor_homography in it is replaced by the identity)."""
    import numpy as np

    from flocking_core.checks import read_yaml
    from flocking_core.vision.camera import calibration_from_dict

    info = read_yaml(Path(path))
    if isinstance(info, dict):
        info = {**info, "floor_homography": {"rows": 3, "cols": 3, "data": np.eye(3).ravel().tolist()}}
    return calibration_from_dict(info, path)


def _read_image(path: str, lens: Calibration, camera_info: str) -> Any:
    """Read an image of the lens's size; CalibrationError if unreadable or of another size."""
    import cv2

    from flocking_core.vision.camera import CalibrationError

    image = cv2.imread(path, cv2.IMREAD_COLOR) if Path(path).is_file() else None  # no OpenCV warning when missing
    if image is None:
        raise CalibrationError(f"{path}: cannot read the image (missing file or unknown format)")
    if (image.shape[1], image.shape[0]) != (lens.width, lens.height):
        raise CalibrationError(f"{path}: image is {image.shape[1]}x{image.shape[0]} px but {camera_info} is "
                               f"{lens.width}x{lens.height}")
    return image


def _pose(text: str) -> tuple[float, float, float]:
    """Parse ``X,Y,YAW`` (m, m, deg) into (x, y, yaw rad); CalibrationError if malformed."""
    from flocking_core.vision.camera import CalibrationError

    try:
        x, y, yaw = (float(part) for part in text.split(","))
    except ValueError:
        raise CalibrationError(f"--board-pose {text!r}: expected X,Y,YAW (m, m, deg), e.g. 0.5,0.5,0") from None
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise CalibrationError(f"--board-pose {text!r}: not finite")
    return x, y, math.radians(yaw)


def _chessboards(args: argparse.Namespace, lens: Calibration, options: FitOptions) -> tuple[FloorFit, str]:
    """Fit from the --chessboard images and their --board-pose."""
    from flocking_core.vision.camera import CalibrationError
    from flocking_core.vision.chessboard import fit_chessboards, parse_board

    if args.board is None or args.square is None:
        raise CalibrationError("--chessboard needs --board COLSxROWS and --square M")
    poses = args.board_pose or []
    if len(poses) != len(args.chessboard):
        raise CalibrationError(f"{len(args.chessboard)} --chessboard images but {len(poses)} --board-pose: "
                               "give one pose per image")
    board = parse_board(args.board, args.square)
    board_poses = [_pose(pose) for pose in poses]
    views = [(_read_image(path, lens, args.camera_info), pose) for path, pose in zip(args.chessboard, board_poses)]
    fit = fit_chessboards(views, board, lens, options, list(args.chessboard))
    return fit, f"{len(views)} chessboard image(s) ({board.cols}x{board.rows}, {board.square:g} m squares)"


def _fit(args: argparse.Namespace, lens: Calibration, options: FitOptions) -> tuple[FloorFit, str]:
    """Run the fit the arguments ask for; return it and a description of its source."""
    from flocking_core.vision.calibrate import fit_image, fit_points, load_points, load_target
    from flocking_core.vision.camera import CalibrationError

    if args.target is not None and args.image is None:
        raise CalibrationError("--target goes with --image")
    if args.chessboard is None and (args.board is not None or args.square is not None or args.board_pose):
        raise CalibrationError("--board, --square and --board-pose go with --chessboard")
    if args.points is not None:
        pixels, world = load_points(args.points)
        return fit_points(pixels, world, lens, options), f"{len(pixels)} points from {args.points}"
    if args.image is not None:
        if args.target is None:
            raise CalibrationError("--image needs --target TARGET.yaml (the markers' floor positions)")
        target = load_target(args.target)
        fit = fit_image(_read_image(args.image, lens, args.camera_info), target, lens, options)
        return fit, f"{args.image} with target {args.target}"
    return _chessboards(args, lens, options)


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Run ``flock calibrate``; return the exit status (0)."""
    from flocking_core.vision.camera import save_calibration
    from flocking_core.vision.floor_fit import MISSED, REJECTED, USED, FitOptions

    options = FitOptions(args.threshold, args.arena, args.min_coverage)
    lens = _lens(args.camera_info)
    fit, source = _fit(args, lens, options)
    save_calibration(fit.calibration, args.out, (fit.error_px, fit.error_mm), fit.report(source))
    print(fit.table())
    for warning in fit.warnings:
        print(f"flock calibrate: warning: {warning}", file=sys.stderr)
    print(f"{fit.count(USED)} used, {fit.count(REJECTED)} rejected (threshold {options.threshold_px:g} px), "
          f"{fit.count(MISSED)} missed; coverage {100 * fit.coverage:.0f} % of {fit.coverage_of}; "
          f"lens {lens.distortion_model}")
    print(f"calibration from {source}: reprojection error {fit.error_px:.3f} px RMS, {fit.error_mm:.2f} mm RMS; "
          f"written to {args.out}")
    return 0
