"""``flock calibrate``: the overhead camera's floor calibration, from listed floor points or an image.

``register(subparsers)`` adds the sub-command; its handler writes a calibration YAML (ROS camera_info
layout plus ``floor_homography``) and prints the RMS reprojection error in pixels and millimetres.
The lens (``camera_matrix``, ``distortion_coefficients``, image size) comes from ``--camera-info``, a
camera_info YAML as written by the ROS camera calibrator (a ``floor_homography`` in it is ignored).
User errors (missing file, malformed YAML, too few or degenerate points, no target marker in the
image) raise ValueError subclasses, which ``flock`` prints as one line with exit status 2.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from flock_cli.options import FORMATTER

__all__ = ["register", "cmd_calibrate"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``flock calibrate`` to a ``flock`` sub-parser set."""
    p = subparsers.add_parser(
        "calibrate", help="compute the overhead camera's floor calibration (homography to world metres)",
        description="Fit the floor homography (undistorted pixels -> world floor x, y in metres) of the overhead "
        "camera from listed floor points (--points) or from an image of ArUco markers at known floor positions "
        "(--image with --target), and write a calibration YAML for the tracker. Prints the RMS reprojection "
        "error in pixels and millimetres.", formatter_class=FORMATTER)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--points", metavar="FILE.yaml",
                        help="floor points: 'points: [{pixel: [u, v], world: [x, y]}, ...]' (at least 4)")
    source.add_argument("--image", metavar="IMG", help="an image of the calibration target (needs --target)")
    p.add_argument("--target", metavar="TARGET.yaml",
                   help="the target's markers: 'markers: [{id, x, y, size, yaw}]' (m, deg), 'dictionary'")
    p.add_argument("--camera-info", required=True, metavar="CAM.yaml",
                   help="the lens calibration (ROS camera_info YAML: image size, camera matrix, plumb_bob)")
    p.add_argument("--out", required=True, metavar="CAL.yaml", help="where to write the calibration")
    p.set_defaults(func=cmd_calibrate)


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Run ``flock calibrate``; return the exit status (0)."""
    import cv2
    import numpy as np

    from flocking_core.checks import read_yaml
    from flocking_core.vision.calibrate import calibrate_from_image, calibrate_from_points, load_points, load_target
    from flocking_core.vision.camera import CalibrationError, calibration_from_dict, save_calibration

    info = read_yaml(Path(args.camera_info))
    if isinstance(info, dict):
        info = {**info, "floor_homography": {"rows": 3, "cols": 3, "data": np.eye(3).ravel().tolist()}}
    lens = calibration_from_dict(info, args.camera_info)
    if args.points is not None:
        if args.target is not None:
            raise CalibrationError("--target goes with --image, not with --points")
        pixels, world = load_points(args.points)
        cal, error_px, error_mm = calibrate_from_points(pixels, world, lens.K, lens.dist, lens.width, lens.height,
                                                        lens.name)
        source = f"{len(pixels)} points from {args.points}"
    else:
        if args.target is None:
            raise CalibrationError("--image needs --target TARGET.yaml (the markers' floor positions)")
        target = load_target(args.target)
        image = cv2.imread(args.image, cv2.IMREAD_COLOR)
        if image is None:
            raise CalibrationError(f"{args.image}: cannot read the image (missing file or unknown format)")
        if (image.shape[1], image.shape[0]) != (lens.width, lens.height):
            raise CalibrationError(f"{args.image}: image is {image.shape[1]}x{image.shape[0]} px but "
                                   f"{args.camera_info} is {lens.width}x{lens.height}")
        cal, error_px, error_mm = calibrate_from_image(image, target, lens.K, lens.dist, lens.name)
        source = f"{args.image} with target {args.target}"
    save_calibration(cal, args.out, (error_px, error_mm))
    print(f"calibration from {source}: reprojection error {error_px:.3f} px RMS, {error_mm:.2f} mm RMS; "
          f"written to {args.out}")
    return 0
