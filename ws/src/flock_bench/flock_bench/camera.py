"""The camera driver of ``flock bench tracker --ros``: pre-rendered frames published as a ROS camera driver does.

``python -m flock_bench.camera --encoding bgr8 --fps 30 --seconds 20`` simulates a trial of ``--world``
with the batch engine, renders ``--loop`` consecutive 1080p frames of it (``Renderer``, as ``flock bench
tracker`` does) and encodes each once, before anything is sent (encoding is the camera's work, not the
tracker's). It then publishes them in ping-pong order (0..L-1, L-2..1, ...: the robots move continuously) on
``/camera/image_raw`` (``sensor_msgs/Image``) or, for jpeg/png, ``/camera/image_raw/compressed``
(``CompressedImage``), with ``/camera/camera_info``, best effort keep last 5 (what ``rclcpp::SensorDataQoS``
drivers such as v4l2_camera and usb_cam offer; reliable with ``--reliable``), each stamped with its send time
(system clock, ns). Before the first frame the start poses go out on ``/sim/poses`` (the tracker initialises
its tracks from them). Lines on stdout: ``measure <ns>`` when the ``--warmup`` s are over, then a JSON object:
frames sent in the measured part, its duration (s), this process's CPU seconds and publish() call times (ms).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import numpy as np

from flock_bench.tracker_ros import COMPRESSED

MATCH_TIMEOUT_S = 120.0  # s: the tracker's start-up (numba, OpenCV) on a loaded machine


def add_camera_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of the bench camera process."""
    from flocking_ros.image_io import RAW_ENCODINGS

    parser.add_argument("--encoding", choices=RAW_ENCODINGS + COMPRESSED, default="bgr8")
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--seconds", type=float, default=20.0, help="measured seconds of frames")
    parser.add_argument("--warmup", type=float, default=3.0, help="seconds of frames sent before measuring")
    parser.add_argument("--world", default="obs1")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--loop", type=int, default=60, help="frames rendered, then replayed back and forth")
    parser.add_argument("--quality", type=int, default=90, help="JPEG quality")
    parser.add_argument("--reliable", action="store_true", help="publish the frames reliable")


def render_loop(world_name: str, seed: int, fps: float, count: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """Return ``count`` consecutive camera-rate poses (count, n, 3) of a batch-engine trial and their BGR frames."""
    from flock_bench.tracker import camera_clip, simulate
    from flocking_core.ld.robot import load_robot
    from flocking_core.vision.camera import CameraModel
    from flocking_core.vision.render import RenderConfig, Renderer
    from flocking_core.world.layout import load_world

    time_s, poses = next(simulate(world_name, max(2.0 * count / fps, 10.0), seed))
    clip = camera_clip(time_s, poses, fps)
    if len(clip.t) < count:
        raise ValueError(f"the trial of {world_name} gave {len(clip.t)} frames, fewer than --loop {count}")
    world = load_world(world_name)
    renderer = Renderer(world, load_robot("moorebot"), CameraModel.default(world.arena_side),
                        RenderConfig(fps=fps, seed=seed, drop_probability=0.0))
    frames = []
    for f in range(count):
        image = renderer.render(clip.poses[f], clip.velocities[f], f)
        if image is None:
            raise ValueError("the renderer dropped a frame with drop_probability 0")
        frames.append(image)
    return clip.poses[:count], frames


def encode_frames(frames: list[np.ndarray], encoding: str, quality: int) -> list[Any]:
    """Return one message (Image or CompressedImage, stamp to be set) per frame, encoded as ``encoding``."""
    from flocking_ros.image_io import compressed_to_msg, image_to_msg

    if encoding in COMPRESSED:
        return [compressed_to_msg(frame, 0, codec=encoding, quality=quality) for frame in frames]
    return [image_to_msg(frame, 0, encoding=encoding) for frame in frames]


def ping_pong(count: int, index: int) -> int:
    """Frame of the loop shown at send ``index``: 0, 1, ..., count-1, count-2, ..., 1, 0, 1, ..."""
    if count < 2:
        return 0
    period = 2 * count - 2
    k = index % period
    return k if k < count else period - k


def wait_for(done: Any, timeout: float, what: str) -> None:
    """Sleep in short steps until ``done()``; ValueError naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline:
            raise ValueError(f"bench camera: {what} within {timeout:.0f} s")
        time.sleep(0.05)


def publish(args: argparse.Namespace, poses: np.ndarray, messages: list[Any]) -> dict[str, Any]:
    """Publish the start poses, then the frames at ``--fps`` (warm-up, then measured); return the figures."""
    import rclpy
    from geometry_msgs.msg import PoseArray
    from rclpy.node import Node
    from sensor_msgs.msg import CameraInfo, CompressedImage, Image

    from flocking_core.vision.camera import Calibration, CameraModel
    from flocking_core.world.layout import load_world
    from flocking_ros.adapter import FRAMES, FRAMES_RELIABLE, RELIABLE, fill_pose_array, to_stamp
    from flocking_ros.image_io import camera_info_msg

    rclpy.init()
    node = Node("bench_camera")
    qos = FRAMES_RELIABLE if args.reliable else FRAMES
    compressed = args.encoding in COMPRESSED
    image_pub = node.create_publisher(CompressedImage if compressed else Image,
                                      "/camera/image_raw/compressed" if compressed else "/camera/image_raw", qos)
    info_pub = node.create_publisher(CameraInfo, "/camera/camera_info", qos)
    init_pub = node.create_publisher(PoseArray, "/sim/poses", RELIABLE)
    wait_for(lambda: image_pub.get_subscription_count() > 0 and init_pub.get_subscription_count() > 0,
             MATCH_TIMEOUT_S, "no tracker subscribed to the frames and /sim/poses")
    init = PoseArray()
    init.header.frame_id = "world"
    fill_pose_array(init, poses[0], time.time_ns())
    init_pub.publish(init)
    time.sleep(0.5)  # the start poses are applied at the next frame: let them arrive first
    info = camera_info_msg(Calibration.from_camera(CameraModel.default(load_world(args.world).arena_side)), 0)
    warm, measured = int(round(args.warmup * args.fps)), int(round(args.seconds * args.fps))
    calls: list[float] = []
    start = time.monotonic()
    cpu0 = t0 = 0.0
    for i in range(warm + measured):
        target = start + i / args.fps
        time.sleep(max(0.0, target - time.monotonic()))
        if i == warm:
            cpu0, t0 = time.process_time(), time.monotonic()
            print(f"measure {time.time_ns()}", flush=True)
        msg = messages[ping_pong(len(messages), i)]
        msg.header.stamp = info.header.stamp = to_stamp(time.time_ns())
        before = time.perf_counter()
        info_pub.publish(info)
        image_pub.publish(msg)
        if i >= warm:
            calls.append(time.perf_counter() - before)
    figures = {"sent": measured, "seconds": time.monotonic() - t0, "cpu_s": time.process_time() - cpu0,
               "publish_ms_p50": 1e3 * float(np.percentile(calls, 50)),
               "publish_ms_p99": 1e3 * float(np.percentile(calls, 99))}
    time.sleep(0.5)  # the last frames are still on their way: keep the writer alive
    node.destroy_node()
    rclpy.try_shutdown()
    return figures


def main(argv: list[str] | None = None) -> int:
    """Render, encode and publish; print ``measure <ns>`` then the JSON figures; exit status 2 on bad options."""
    parser = argparse.ArgumentParser(prog="bench_camera", description=__doc__.split("\n")[0])
    add_camera_arguments(parser)
    args = parser.parse_args(argv)
    try:
        if args.fps <= 0 or args.seconds <= 0 or args.warmup < 0 or args.loop < 1:
            raise ValueError("--fps, --seconds and --loop must be positive, --warmup not negative")
        poses, frames = render_loop(args.world, args.seed, args.fps, args.loop)
        messages = encode_frames(frames, args.encoding, args.quality)
        figures = publish(args, poses, messages)
    except ValueError as error:
        print(f"bench_camera: error: {error}", file=sys.stderr)
        return 2
    print(json.dumps(figures), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
