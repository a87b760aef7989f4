"""Camera frames as ROS messages: numpy images <-> ``sensor_msgs/Image``, Calibration <-> ``CameraInfo``.

Images are OpenCV convention: uint8 (H, W, 3) BGR ("bgr8") or (H, W) grey ("mono8"); pixel
(u, v) = (column, row). ``CameraInfo`` carries the intrinsics (plumb_bob); the floor homography is
not part of it and comes from the calibration file.
"""
from __future__ import annotations

import numpy as np
from sensor_msgs.msg import CameraInfo, Image

from flocking_core.vision.camera import Calibration, CalibrationError
from flocking_ros.adapter import to_stamp

CHANNELS = {"bgr8": 3, "rgb8": 3, "mono8": 1}  # encodings read; bgr8 and mono8 are written


class ImageError(ValueError):
    """An image message that cannot be read as an 8-bit frame (encoding, size or data length)."""


def image_to_msg(image: np.ndarray, ns: int, frame_id: str = "overhead_camera") -> Image:
    """Return a ``sensor_msgs/Image`` of a uint8 BGR (H, W, 3) or grey (H, W) image, stamped ``ns``."""
    if image.dtype != np.uint8 or image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise ImageError(f"image_to_msg: expected uint8 (H, W, 3) or (H, W), got {image.dtype} {image.shape}")
    msg = Image()
    msg.header.stamp = to_stamp(ns)
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(image.shape[0]), int(image.shape[1])
    msg.encoding = "bgr8" if image.ndim == 3 else "mono8"
    msg.is_bigendian = 0
    msg.step = msg.width * (3 if image.ndim == 3 else 1)
    msg.data = np.ascontiguousarray(image).tobytes()
    return msg


def image_from_msg(msg: Image) -> np.ndarray:
    """Return the frame of an Image message: BGR (H, W, 3) for colour, (H, W) for mono8; ImageError if unreadable."""
    channels = CHANNELS.get(msg.encoding)
    if channels is None:
        raise ImageError(f"image encoding {msg.encoding!r} not supported (use one of {', '.join(CHANNELS)})")
    row = msg.width * channels
    if msg.width == 0 or msg.height == 0 or msg.step < row:
        raise ImageError(f"image of {msg.width}x{msg.height} with step {msg.step}: empty or inconsistent size")
    data = np.frombuffer(msg.data, dtype=np.uint8)
    if data.size != msg.step * msg.height:
        raise ImageError(f"image data has {data.size} bytes, expected step * height = {msg.step * msg.height}")
    rows = data.reshape(msg.height, msg.step)[:, :row]
    image = rows.reshape(msg.height, msg.width, channels) if channels == 3 else rows.reshape(msg.height, msg.width)
    if msg.encoding == "rgb8":
        image = image[:, :, ::-1]
    return np.ascontiguousarray(image)


def camera_info_msg(cal: Calibration, ns: int, frame_id: str = "overhead_camera") -> CameraInfo:
    """Return the ``sensor_msgs/CameraInfo`` of ``cal`` (its lens model, unrectified: R = I, P = [K | 0])."""
    msg = CameraInfo()
    msg.header.stamp = to_stamp(ns)
    msg.header.frame_id = frame_id
    msg.width, msg.height = int(cal.width), int(cal.height)
    msg.distortion_model = cal.distortion_model
    msg.d = [float(x) for x in np.asarray(cal.dist).ravel()]
    msg.k = [float(x) for x in np.asarray(cal.K).ravel()]
    msg.r = [float(x) for x in np.eye(3).ravel()]
    msg.p = [float(x) for x in np.column_stack([cal.K, np.zeros(3)]).ravel()]
    return msg


def calibration_from_camera_info(msg: CameraInfo, floor_homography: np.ndarray, name: str = "overhead") -> Calibration:
    """Return the Calibration of a camera_info's intrinsics and a floor homography (undistorted px -> m).

    Lens models: plumb_bob (5 coefficients; none = no distortion) and rational_polynomial (8); any other
    (equidistant, ...) or a wrong coefficient count is a CalibrationError naming it.
    """
    from flocking_core.vision.camera import check_distortion

    if not (msg.distortion_model in ("plumb_bob", "") and len(msg.d) == 0):
        check_distortion(msg.distortion_model or "plumb_bob", len(msg.d), "camera_info")
    K = np.asarray(msg.k, dtype=np.float64).reshape(3, 3)
    if msg.width == 0 or msg.height == 0 or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise CalibrationError(f"camera_info: not calibrated (size {msg.width}x{msg.height}, K {K.tolist()})")
    dist = np.asarray(msg.d, dtype=np.float64) if len(msg.d) else np.zeros(5)
    H = np.asarray(floor_homography, dtype=np.float64).reshape(3, 3)
    return Calibration(int(msg.width), int(msg.height), K, dist, H / H[2, 2], name)
