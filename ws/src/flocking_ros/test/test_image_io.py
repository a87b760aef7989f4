"""Camera encodings read as drivers send them: round trips against OpenCV on a rendered frame, and refusals.

Every raw encoding of ``image_io.RAW_ENCODINGS`` and the compressed transport (JPEG, PNG, image_transport's
format strings) is written and read back, BGR and grey, and compared with OpenCV's own conversions of the
same rendered frame; every malformed message is refused with a one-line reason naming what is wrong.
"""
from __future__ import annotations

from typing import Any, Callable

import cv2
import numpy as np
import pytest

from flocking_ros.image_io import (
    RAW_ENCODINGS,
    ImageError,
    compressed_codec,
    compressed_to_msg,
    image_from_compressed,
    image_from_msg,
    image_to_msg,
)

EXACT = ("bgr8", "rgb8", "bgra8", "rgba8")
YUV = {"yuv422": "uyvy", "uyvy": "uyvy", "yuv422_yuy2": "yuyv", "yuyv": "yuyv"}
BAYER = ("bayer_rggb8", "bayer_bggr8", "bayer_gbrg8", "bayer_grbg8")


@pytest.fixture(scope="module")
def frame() -> np.ndarray:
    """Return a rendered 480x270 BGR frame of five robots in obs1 (markers, noise, lighting gradient)."""
    from flocking_core.ld.robot import load_robot
    from flocking_core.vision.camera import CameraModel
    from flocking_core.vision.render import RenderConfig, Renderer
    from flocking_core.world.layout import with_robot_count
    from flocking_core.world.start import start_poses

    world, robot = with_robot_count("obs1", 5), load_robot("moorebot")
    image = Renderer(world, robot, CameraModel.default(world.arena_side, 480, 270), RenderConfig(seed=1)).render(
        start_poses(world, robot, 3), frame=1)
    assert image is not None
    return image


def _grey(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def _imdecode(data: Any, flag: int) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(data, np.uint8), flag)
    assert image is not None
    return image


@pytest.mark.parametrize("encoding", RAW_ENCODINGS)
def test_raw_encodings_round_trip(frame: np.ndarray, encoding: str) -> None:
    msg = image_to_msg(frame, 7, encoding=encoding)
    assert msg.encoding == encoding and (msg.width, msg.height) == (480, 270)
    colour, grey = image_from_msg(msg), image_from_msg(msg, grey=True)
    assert grey.shape == (270, 480) and grey.dtype == np.uint8 and grey.flags.c_contiguous
    if encoding in EXACT:
        assert np.array_equal(colour, frame) and np.array_equal(grey, _grey(frame))
    elif encoding == "mono8":
        assert np.array_equal(colour, _grey(frame)) and np.array_equal(grey, _grey(frame))
    elif encoding in YUV:
        code = cv2.COLOR_BGR2YUV_UYVY if YUV[encoding] == "uyvy" else cv2.COLOR_BGR2YUV_YUY2
        back = cv2.COLOR_YUV2BGR_UYVY if YUV[encoding] == "uyvy" else cv2.COLOR_YUV2BGR_YUY2
        packed = cv2.cvtColor(frame, code)
        data = np.frombuffer(msg.data, np.uint8)
        luma = data[1::2] if YUV[encoding] == "uyvy" else data[0::2]  # ROS "yuv422" is UYVY: U Y0 V Y1
        assert np.array_equal(luma, packed[:, :, 1 if YUV[encoding] == "uyvy" else 0].ravel())
        assert np.array_equal(colour, cv2.cvtColor(packed, back))
        assert np.abs(colour.astype(int) - frame).mean() < 2.0
        assert np.abs(grey.astype(int) - _grey(frame)).max() <= 1  # video-range Y stretched to the grey of BGR
    else:
        assert np.abs(colour.astype(int) - frame).mean() < 3.0  # demosaicked: only edges differ
        assert np.abs(grey.astype(int) - _grey(frame)).mean() < 2.0


@pytest.mark.parametrize("encoding", BAYER)
def test_bayer_patterns_keep_red_and_blue_apart(encoding: str) -> None:
    patch = np.empty((16, 16, 3), np.uint8)
    patch[:] = (10, 60, 200)  # BGR: a red patch; a pattern read wrongly would make it blue
    colour = image_from_msg(image_to_msg(patch, 0, encoding=encoding))
    assert np.array_equal(colour[8, 8], patch[8, 8])


def test_padded_rows_are_read(frame: np.ndarray) -> None:
    for encoding in ("bgr8", "yuv422", "mono8"):
        msg = image_to_msg(frame, 0, encoding=encoding)
        rows = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.step)
        padded = np.zeros((msg.height, msg.step + 64), np.uint8)
        padded[:, :msg.step] = rows
        msg.step += 64
        msg.data = padded.tobytes()
        assert np.array_equal(image_from_msg(msg, grey=True), image_from_msg(image_to_msg(frame, 0, encoding=encoding),
                                                                             grey=True))


def test_compressed_round_trip(frame: np.ndarray) -> None:
    jpeg = compressed_to_msg(frame, 3, quality=90)
    assert jpeg.format == "bgr8; jpeg compressed bgr8" and (jpeg.header.stamp.sec, jpeg.header.stamp.nanosec) == (0, 3)
    assert np.array_equal(image_from_compressed(jpeg), _imdecode(jpeg.data, cv2.IMREAD_COLOR))
    assert np.array_equal(image_from_compressed(jpeg, grey=True), _imdecode(jpeg.data, cv2.IMREAD_GRAYSCALE))
    assert np.abs(image_from_compressed(jpeg).astype(int) - frame).mean() < 3.0
    png = compressed_to_msg(frame, 0, codec="png")
    assert png.format == "bgr8; png compressed bgr8" and np.array_equal(image_from_compressed(png), frame)
    png_grey = image_from_compressed(png, grey=True)  # libpng's own RGB-to-grey: within a level of OpenCV's
    assert np.array_equal(png_grey, _imdecode(png.data, cv2.IMREAD_GRAYSCALE))
    assert np.abs(png_grey.astype(int) - _grey(frame)).max() <= 1
    for fmt in ("png", "PNG", "bgr8; png compressed bgr8", "mono8; png compressed "):
        png.format = fmt
        assert np.array_equal(image_from_compressed(png), frame)
    png.format = "rgb8; png compressed rgb8"  # the pixels are RGB-ordered: read back as BGR
    assert np.array_equal(image_from_compressed(png), frame[:, :, ::-1])
    assert np.array_equal(image_from_compressed(png, grey=True), cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY))
    grey = compressed_to_msg(_grey(frame), 0, codec="png")
    assert grey.format == "mono8; png compressed mono8" and np.array_equal(image_from_compressed(grey), _grey(frame))
    assert compressed_codec("jpeg") == ("jpeg", False) and compressed_codec("rgb8; jpeg compressed bgr8")[0] == "jpeg"


def _raw(encoding: str = "bgr8", width: int = 8, height: int = 6, step: int = -1, size: int = -1) -> Any:
    from sensor_msgs.msg import Image

    bpp = {"bgr8": 3, "yuv422": 2, "yuyv": 2}.get(encoding, 1)
    step = width * bpp if step < 0 else step
    return Image(encoding=encoding, width=width, height=height, step=step,
                 data=bytes(step * height if size < 0 else size))


def _compressed(fmt: str = "jpeg", data: bytes = b"") -> Any:
    from sensor_msgs.msg import CompressedImage

    return CompressedImage(format=fmt, data=data)


def _jpeg_head() -> bytes:
    ok, encoded = cv2.imencode(".jpg", np.full((64, 64), 128, np.uint8))
    assert ok
    return encoded.tobytes()[:40]


MALFORMED: list[tuple[str, Callable[[], np.ndarray], str]] = [
    ("unknown encoding", lambda: image_from_msg(_raw("16UC1")), "16UC1.*not supported"),
    ("short data", lambda: image_from_msg(_raw(size=100)), "100 bytes, expected"),
    ("long data", lambda: image_from_msg(_raw(size=200)), "200 bytes, expected"),
    ("step below a row", lambda: image_from_msg(_raw(step=20)), "step 20.*at least width"),
    ("zero width", lambda: image_from_msg(_raw(width=0, step=0)), "empty or inconsistent"),
    ("zero height", lambda: image_from_msg(_raw(height=0)), "empty or inconsistent"),
    ("odd yuv422 width", lambda: image_from_msg(_raw("yuv422", width=7)), "odd width 7"),
    ("odd yuyv width", lambda: image_from_msg(_raw("yuyv", width=5)), "odd width 5"),
    ("one-row bayer", lambda: image_from_msg(_raw("bayer_rggb8", height=1)), "Bayer mosaic needs 2x2"),
    ("empty jpeg", lambda: image_from_compressed(_compressed("bgr8; jpeg compressed bgr8")), "no data"),
    ("not a jpeg", lambda: image_from_compressed(_compressed("jpeg", b"\x89PNG\r\n" + bytes(50))), "not a JPEG"),
    ("not a png", lambda: image_from_compressed(_compressed("png", b"\xff\xd8" + bytes(50))), "not a PNG"),
    ("corrupt jpeg", lambda: image_from_compressed(_compressed("jpeg", b"\xff\xd8" + bytes(500))), "cannot be decoded"),
    ("truncated jpeg", lambda: image_from_compressed(_compressed("jpeg", _jpeg_head())), "cannot be decoded"),
    ("depth image", lambda: image_from_compressed(_compressed("16UC1; compressedDepth png")), "compressedDepth"),
    ("theora", lambda: image_from_compressed(_compressed("theora", b"x")), "'theora' not supported"),
    ("empty format", lambda: image_from_compressed(_compressed("", b"\xff\xd8")), "'' not supported"),
]


@pytest.mark.parametrize("what,read,reason", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_messages_are_refused_with_a_reason(what: str, read: Callable[[], np.ndarray], reason: str) -> None:
    with pytest.raises(ImageError, match=reason) as caught:
        read()
    assert "\n" not in str(caught.value)


def test_unencodable_images_are_refused(frame: np.ndarray) -> None:
    with pytest.raises(ImageError, match="even width"):
        image_to_msg(frame[:, :479], 0, encoding="yuv422")
    with pytest.raises(ImageError, match="grey image"):
        image_to_msg(_grey(frame), 0, encoding="bayer_rggb8")
    with pytest.raises(ImageError, match="codec"):
        compressed_to_msg(frame, 0, codec="webp")
