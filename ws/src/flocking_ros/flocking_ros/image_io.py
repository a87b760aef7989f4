"""Camera frames as ROS messages: numpy images <-> ``Image`` / ``CompressedImage``, Calibration <-> ``CameraInfo``.

Images are OpenCV convention: uint8 (H, W, 3) BGR or (H, W) grey; pixel (u, v) = (column, row).
``image_from_msg`` reads the encodings camera drivers send (``RAW_ENCODINGS``: bgr8, rgb8, mono8, bgra8,
rgba8, yuv422 = uyvy (ROS's "yuv422" is UYVY), yuv422_yuy2 = yuyv, the four 8-bit Bayer mosaics) and
``image_from_compressed`` the JPEG and PNG of image_transport's ``compressed`` plugin (format strings such
as "bgr8; jpeg compressed bgr8", "jpeg", "png"); with ``grey=True`` both return the (H, W) grey frame a
tracker needs, by the cheapest route (the Y plane of YUV, the JPEG's luma, a Bayer-to-grey demosaic).
Anything unreadable raises ImageError with a one-line reason. ``CameraInfo`` carries the intrinsics
(plumb_bob); the floor homography is not part of it and comes from the calibration file.
"""
from __future__ import annotations

import array

import cv2
import numpy as np
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from flocking_core.vision.camera import Calibration, CalibrationError
from flocking_ros.adapter import to_stamp

# encoding -> (bytes per pixel, cv2 code to BGR or None, cv2 code to grey or None: already grey)
_RAW: dict[str, tuple[int, int | None, int | None]] = {
    "bgr8": (3, None, cv2.COLOR_BGR2GRAY), "rgb8": (3, cv2.COLOR_RGB2BGR, cv2.COLOR_RGB2GRAY),
    "mono8": (1, None, None), "bgra8": (4, cv2.COLOR_BGRA2BGR, cv2.COLOR_BGRA2GRAY),
    "rgba8": (4, cv2.COLOR_RGBA2BGR, cv2.COLOR_RGBA2GRAY),
    "yuv422": (2, cv2.COLOR_YUV2BGR_UYVY, cv2.COLOR_YUV2GRAY_UYVY),
    "uyvy": (2, cv2.COLOR_YUV2BGR_UYVY, cv2.COLOR_YUV2GRAY_UYVY),
    "yuv422_yuy2": (2, cv2.COLOR_YUV2BGR_YUY2, cv2.COLOR_YUV2GRAY_YUY2),
    "yuyv": (2, cv2.COLOR_YUV2BGR_YUY2, cv2.COLOR_YUV2GRAY_YUY2),
    "bayer_rggb8": (1, cv2.COLOR_BayerRGGB2BGR, cv2.COLOR_BayerRGGB2GRAY),
    "bayer_bggr8": (1, cv2.COLOR_BayerBGGR2BGR, cv2.COLOR_BayerBGGR2GRAY),
    "bayer_gbrg8": (1, cv2.COLOR_BayerGBRG2BGR, cv2.COLOR_BayerGBRG2GRAY),
    "bayer_grbg8": (1, cv2.COLOR_BayerGRBG2BGR, cv2.COLOR_BayerGRBG2GRAY),
}
RAW_ENCODINGS = tuple(_RAW)
YUV_ENCODINGS = ("yuv422", "uyvy", "yuv422_yuy2", "yuyv")
_FROM_BGR = {"rgb8": cv2.COLOR_BGR2RGB, "bgra8": cv2.COLOR_BGR2BGRA, "rgba8": cv2.COLOR_BGR2RGBA,
             "mono8": cv2.COLOR_BGR2GRAY, "yuv422": cv2.COLOR_BGR2YUV_UYVY, "uyvy": cv2.COLOR_BGR2YUV_UYVY,
             "yuv422_yuy2": cv2.COLOR_BGR2YUV_YUY2, "yuyv": cv2.COLOR_BGR2YUV_YUY2}
_BAYER_RED = {"bayer_rggb8": (0, 0), "bayer_bggr8": (1, 1), "bayer_gbrg8": (1, 0), "bayer_grbg8": (0, 1)}
# YUV 4:2:2 from cameras (and OpenCV) is video range, Y 16..235: stretched to the 0..255 of a BGR frame's grey
_VIDEO_TO_FULL = np.clip(np.round((np.arange(256) - 16.0) * 255.0 / 219.0), 0, 255).astype(np.uint8)
CODECS = {"jpeg": (b"\xff\xd8", ".jpg"), "png": (b"\x89PNG", ".png")}  # codec -> (magic bytes, file extension)


class ImageError(ValueError):
    """An image message that cannot be read as an 8-bit frame (encoding, size, data length or compressed data)."""


def _uint8_array(data: bytes | np.ndarray) -> array.array:
    """Return ``data`` as the array('B') a message's uint8[] field stores (one copy, no per-byte check)."""
    return array.array("B", data.tobytes() if isinstance(data, np.ndarray) else data)


def encode_raw(image: np.ndarray, encoding: str) -> np.ndarray:
    """Return the uint8 BGR (H, W, 3) or grey (H, W) ``image`` as the pixels of ``encoding`` (H, W[, C])."""
    grey = image.ndim == 2
    if encoding == ("mono8" if grey else "bgr8"):
        return image
    if encoding in _BAYER_RED:
        if grey:
            raise ImageError(f"cannot make {encoding} of a grey image")
        mosaic = image[:, :, 1].copy()  # green everywhere, then red and blue where the pattern has them
        ry, rx = _BAYER_RED[encoding]
        mosaic[ry::2, rx::2] = image[ry::2, rx::2, 2]
        mosaic[1 - ry::2, 1 - rx::2] = image[1 - ry::2, 1 - rx::2, 0]
        return mosaic
    code = _FROM_BGR.get(encoding)
    if code is None or (grey and encoding != "mono8"):
        raise ImageError(f"cannot encode a {'grey' if grey else 'BGR'} image as {encoding!r}")
    if encoding in YUV_ENCODINGS and image.shape[1] % 2:
        raise ImageError(f"{encoding} needs an even width, got {image.shape[1]}")
    return cv2.cvtColor(image, code)


def image_to_msg(image: np.ndarray, ns: int, frame_id: str = "overhead_camera", encoding: str = "") -> Image:
    """Return a ``sensor_msgs/Image`` of a uint8 BGR (H, W, 3) or grey (H, W) image, stamped ``ns``.

    ``encoding`` (one of ``RAW_ENCODINGS``; default bgr8 for colour, mono8 for grey) is what the message carries.
    """
    if image.dtype != np.uint8 or image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise ImageError(f"image_to_msg: expected uint8 (H, W, 3) or (H, W), got {image.dtype} {image.shape}")
    encoding = encoding or ("bgr8" if image.ndim == 3 else "mono8")
    pixels = np.ascontiguousarray(encode_raw(image, encoding))
    msg = Image()
    msg.header.stamp = to_stamp(ns)
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(image.shape[0]), int(image.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = msg.width * _RAW[encoding][0]
    msg.data = _uint8_array(pixels)
    return msg


def image_from_msg(msg: Image, grey: bool = False) -> np.ndarray:
    """Return the frame of an Image message; ImageError (one line) if it cannot be read.

    ``grey``: the (H, W) grey frame; else BGR (H, W, 3), or (H, W) for mono8.
    """
    spec = _RAW.get(msg.encoding)
    if spec is None:
        raise ImageError(f"image encoding {msg.encoding!r} not supported (use one of {', '.join(RAW_ENCODINGS)})")
    size, to_bgr, to_grey = spec
    row = msg.width * size
    if msg.width == 0 or msg.height == 0 or msg.step < row:
        raise ImageError(f"image of {msg.width}x{msg.height} with step {msg.step}: empty or inconsistent size "
                         f"(step must be at least width * {size} for {msg.encoding})")
    if msg.encoding in YUV_ENCODINGS and msg.width % 2:
        raise ImageError(f"{msg.encoding} image of odd width {msg.width}: 4:2:2 pixels come in pairs")
    if msg.encoding.startswith("bayer") and (msg.width < 2 or msg.height < 2):
        raise ImageError(f"{msg.encoding} image of {msg.width}x{msg.height}: a Bayer mosaic needs 2x2 pixels")
    data = np.frombuffer(msg.data, dtype=np.uint8)
    if data.size != msg.step * msg.height:
        raise ImageError(f"image data has {data.size} bytes, expected step * height = {msg.step * msg.height}")
    rows = data.reshape(msg.height, msg.step)[:, :row]
    pixels = rows.reshape(msg.height, msg.width, size) if size > 1 else rows
    code = to_grey if grey else to_bgr
    if code is None:
        return np.ascontiguousarray(pixels)
    image = cv2.cvtColor(pixels, code)
    return cv2.LUT(image, _VIDEO_TO_FULL) if grey and msg.encoding in YUV_ENCODINGS else image


def compressed_codec(fmt: str) -> tuple[str, bool]:
    """Return (codec, rgb) of a CompressedImage ``format``: "jpeg" or "png", and whether its pixels are RGB-ordered.

    Accepts image_transport's "ORIG; jpeg compressed bgr8" / "ORIG; png compressed TARGET" and the bare "jpeg",
    "jpg", "png"; ImageError for anything else (compressedDepth, theora, ...).
    """
    text = fmt.strip().lower()
    if "compresseddepth" in text:
        raise ImageError(f"compressed format {fmt!r} is a depth image (compressedDepth): not a camera frame")
    words = text.replace(";", " ").split()
    codecs = [c for c in CODECS if c in words or (c == "jpeg" and "jpg" in words)]
    if len(codecs) != 1:
        raise ImageError(f"compressed format {fmt!r} not supported (jpeg or png, as image_transport's compressed "
                         "plugin writes them)")
    target = text.split("compressed", 1)[1].strip() if "compressed" in text else ""
    return codecs[0], target.startswith("rgb")


def image_from_compressed(msg: CompressedImage, grey: bool = False) -> np.ndarray:
    """Return the frame of a CompressedImage (JPEG or PNG); ImageError (one line) if it cannot be read.

    ``grey``: the (H, W) grey frame; else BGR (H, W, 3), or (H, W) for a grey image.
    """
    codec, rgb = compressed_codec(msg.format)
    data = np.frombuffer(msg.data, dtype=np.uint8)
    if data.size == 0:
        raise ImageError(f"compressed image ({msg.format!r}) has no data")
    magic = CODECS[codec][0]
    if data[:len(magic)].tobytes() != magic:
        raise ImageError(f"compressed image data ({data.size} bytes) is not a {codec.upper()} (format {msg.format!r})")
    flag = cv2.IMREAD_GRAYSCALE if grey and not rgb else cv2.IMREAD_COLOR if rgb else cv2.IMREAD_ANYCOLOR
    image = cv2.imdecode(data, flag)
    if image is None or image.size == 0:
        raise ImageError(f"compressed {codec.upper()} of {data.size} bytes cannot be decoded (truncated or corrupt)")
    if rgb:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY if grey else cv2.COLOR_RGB2BGR)
    return image


def compressed_to_msg(image: np.ndarray, ns: int, frame_id: str = "overhead_camera", codec: str = "jpeg",
                      quality: int = 90) -> CompressedImage:
    """Return a ``sensor_msgs/CompressedImage`` (JPEG of ``quality`` or PNG) of a BGR or grey image, stamped ``ns``."""
    if codec not in CODECS:
        raise ImageError(f"compressed_to_msg: codec {codec!r} not supported (jpeg or png)")
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if codec == "jpeg" else []
    ok, encoded = cv2.imencode(CODECS[codec][1], image, params)
    if not ok:
        raise ImageError(f"compressed_to_msg: OpenCV could not encode a {image.dtype} {image.shape} image as {codec}")
    kind = "bgr8" if image.ndim == 3 else "mono8"
    msg = CompressedImage()
    msg.header.stamp = to_stamp(ns)
    msg.header.frame_id = frame_id
    msg.format = f"{kind}; {codec} compressed {kind}"
    msg.data = _uint8_array(encoded)
    return msg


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
