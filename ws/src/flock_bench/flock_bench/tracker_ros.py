"""``flock bench tracker --ros``: a camera driver and the real tracker node, separate processes, through DDS.

The camera is ``flock_bench.camera`` (pre-rendered 1080p frames of a batch-engine trial, encoded as
``--encoding``, best effort at ``--fps``, stamped with their send time); the tracker is ``python -m
overhead_tracker.tracker_node`` (sensing_gate always, ``transport`` raw or compressed to match). Both run with
the camera DDS profile (``flocking_ros.camera_dds``, ``--dds-profile none``: Fast DDS's defaults). This
process listens on ``/robot_poses`` (one per tracked frame) and ``/robot_0/range_bearing`` (the sensing) and
measures, over the ``--seconds`` after the camera's warm-up: frames tracked per second, frames lost (sent,
never tracked), capture-to-sensing latency p50/p99 (send stamp to the sensing's arrival here, so it includes
DDS both ways), CPU of each process (% of one core) and the tracker's refused frames.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

COMPRESSED = ("jpeg", "png")  # --encoding values sent as CompressedImage (the compressed transport)
START_TIMEOUT_S = 180.0  # s: rendering and encoding the frames, the tracker's start-up


def tracker_command(calibration: str, world: str, compressed: bool, reliable: bool) -> list[str]:
    """Return the tracker node's command line for the bench (every tracked frame gets sensing, no trial manager)."""
    from flock_bringup.graph_config import ros_args

    params = {"world": world, "calibration": calibration, "sensing_gate": "always", "camera_timeout": 5.0,
              "transport": "compressed" if compressed else "raw", "reliable_frames": reliable}
    return [sys.executable, "-m", "overhead_tracker.tracker_node", *ros_args(params)]


def camera_command(args: argparse.Namespace) -> list[str]:
    """Return the bench camera's command line."""
    command = [sys.executable, "-m", "flock_bench.camera", "--encoding", args.encoding, "--fps", str(args.fps),
               "--seconds", str(args.seconds), "--warmup", str(args.warmup), "--world", args.world,
               "--seed", str(args.seed)]
    return command + (["--reliable"] if args.reliable else [])


def cpu_seconds(pid: int) -> float:
    """User + system CPU time (s) of process ``pid`` so far, all its threads (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Listener:
    """The bench's own rclpy node: arrival times (ns) of the tracker's outputs, by frame stamp (ns)."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from flocking_interfaces.msg import RangeBearingArray
        from flocking_ros.adapter import RELIABLE, SENSOR

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("bench_tracker_listener", context=self.context)
        self.poses: dict[int, int] = {}
        self.sensing: dict[int, int] = {}
        self.diagnostics: dict[str, str] = {}
        self.node.create_subscription(PoseArray, "/robot_poses", self._arrival(self.poses), RELIABLE)
        self.node.create_subscription(RangeBearingArray, "/robot_0/range_bearing", self._arrival(self.sensing), SENSOR)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, RELIABLE)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _arrival(self, into: dict[int, int]) -> Callable[[Any], None]:
        """Return a callback noting the first arrival time (ns) of each stamp (ns) in ``into``."""
        from flocking_ros.adapter import stamp_ns

        def note(msg: Any) -> None:
            into.setdefault(stamp_ns(msg.header.stamp), time.time_ns())

        return note

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name == "overhead_tracker":
                self.diagnostics = {kv.key: kv.value for kv in status.values}

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:  # close() shut the context down
            pass

    def close(self) -> None:
        """Stop spinning and shut the listener's context down."""
        import rclpy

        rclpy.try_shutdown(context=self.context)
        self.thread.join(timeout=5.0)
        self.node.destroy_node()


def _stop(process: subprocess.Popen[str]) -> None:
    """Interrupt ``process`` (SIGINT, as Ctrl-C), then kill it if it has not ended within 10 s."""
    if process.poll() is None:
        process.send_signal(2)
        try:
            process.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def bench_env(args: argparse.Namespace) -> dict[str, str]:
    """Environment of the two processes: this one's, a domain of their own, on this host, the DDS profile."""
    from flocking_ros.camera_dds import camera_dds_env

    domain = args.domain if args.domain >= 0 else 150 + os.getpid() % 80
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    if args.dds_profile == "camera":
        env.update(camera_dds_env())
    return env


def _read_camera(camera: subprocess.Popen[str], tracker_pid: int, marks: dict[str, Any]) -> None:
    """Read the camera's stdout: ``measure <ns>`` (CPU of the tracker noted) and the final JSON figures."""
    import json

    assert camera.stdout is not None
    for line in camera.stdout:
        if line.startswith("measure "):
            marks["start_ns"], marks["tracker_cpu0"] = int(line.split()[1]), cpu_seconds(tracker_pid)
        elif line.startswith("{"):
            marks["tracker_cpu1"], marks["camera"] = cpu_seconds(tracker_pid), json.loads(line)


def run_processes(args: argparse.Namespace, calibration: str, logs: Path, listener: Listener) -> dict[str, Any]:
    """Start the tracker and the camera, wait for the camera to finish; return its marks and figures."""
    env = bench_env(args)
    tracker_log = open(logs / "tracker.log", "w")
    command = tracker_command(calibration, args.world, args.encoding in COMPRESSED, args.reliable)
    tracker = subprocess.Popen(command, env=env, stdout=tracker_log, stderr=subprocess.STDOUT, text=True)
    camera = subprocess.Popen(camera_command(args), env=env, stdout=subprocess.PIPE,
                              stderr=open(logs / "camera.log", "w"), text=True)
    marks: dict[str, Any] = {}
    reader = threading.Thread(target=_read_camera, args=(camera, tracker.pid, marks), daemon=True)
    reader.start()
    try:
        camera.wait(timeout=START_TIMEOUT_S + args.warmup + args.seconds)
        reader.join(timeout=5.0)
        time.sleep(0.5)  # the last frames' sensing
    finally:
        _stop(camera)
        _stop(tracker)
        tracker_log.close()
    if "camera" not in marks:
        tail = (logs / "camera.log").read_text()[-800:] + (logs / "tracker.log").read_text()[-800:]
        raise ValueError(f"the bench camera gave no figures (exit {camera.returncode}); logs in {logs}:\n{tail}")
    return marks


def figures_of(args: argparse.Namespace, marks: dict[str, Any], listener: Listener) -> dict[str, Any]:
    """Return the bench's figures from the camera's marks and the listener's arrivals."""
    camera = marks["camera"]
    start = marks["start_ns"]
    tracked = sorted(s for s in listener.poses if s >= start)
    latency = np.array([listener.sensing[s] - s for s in listener.sensing if s >= start], dtype=float) / 1e6
    seconds = float(camera["seconds"])
    pct = (lambda q: round(float(np.percentile(latency, q)), 2)) if latency.size else (lambda q: float("nan"))
    return {"encoding": args.encoding, "fps_camera": args.fps, "seconds": round(seconds, 2),
            "dds_profile": args.dds_profile, "reliable": args.reliable, "frames_sent": camera["sent"],
            "frames_tracked": len(tracked), "frames_lost": camera["sent"] - len(tracked),
            "fps_tracked": round(len(tracked) / seconds, 2) if seconds else float("nan"),
            "latency_ms_p50": pct(50), "latency_ms_p99": pct(99), "latency_ms_max": pct(100),
            "tracker_cpu_percent": round(100.0 * (marks["tracker_cpu1"] - marks["tracker_cpu0"]) / seconds, 1),
            "camera_cpu_percent": round(100.0 * camera["cpu_s"] / seconds, 1),
            "camera_publish_ms_p50": round(camera["publish_ms_p50"], 2),
            "tracker_refused_frames": listener.diagnostics.get("refused_frames", "?"),
            "tracker_latency_ms_p50": listener.diagnostics.get("latency_p50_ms", "?"),  # its last 300 frames
            "tracker_latency_ms_p99": listener.diagnostics.get("latency_p99_ms", "?"),
            "load_average": [round(x, 2) for x in os.getloadavg()]}


def bench_tracker_ros(args: argparse.Namespace) -> dict[str, Any]:
    """``flock bench tracker --ros``: run the camera and the tracker through DDS; return the figures."""
    from flocking_core.vision.camera import Calibration, CameraModel, save_calibration
    from flocking_core.world.layout import load_world

    if args.seconds <= 0 or args.fps <= 0 or args.warmup < 0:
        raise ValueError("--seconds and --fps must be positive, --warmup not negative")
    logs = Path(tempfile.mkdtemp(prefix="flock_bench_tracker_ros_"))
    calibration = logs / "calibration.yaml"
    save_calibration(Calibration.from_camera(CameraModel.default(load_world(args.world).arena_side)), str(calibration))
    os.environ["ROS_DOMAIN_ID"] = bench_env(args)["ROS_DOMAIN_ID"]  # the listener joins the processes' domain
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    listener = Listener()
    try:
        marks = run_processes(args, str(calibration), logs, listener)
    finally:
        listener.close()
    figures = figures_of(args, marks, listener)
    print(f"  {args.encoding} {args.fps:g} fps, DDS profile {args.dds_profile}: {figures['fps_tracked']:.1f} frames/s "
          f"tracked, {figures['frames_lost']} of {figures['frames_sent']} lost, latency p50 "
          f"{figures['latency_ms_p50']:.1f} ms p99 {figures['latency_ms_p99']:.1f} ms, CPU tracker "
          f"{figures['tracker_cpu_percent']:.0f} % camera {figures['camera_cpu_percent']:.0f} %", flush=True)
    return figures


def add_ros_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``flock bench tracker --ros`` (``--fps``, ``--seconds``, ``--world``, ``--seed``: shared)."""
    group = parser.add_argument_group("--ros: the tracker node through DDS")
    group.add_argument("--ros", action="store_true", help="a camera process and the tracker node through DDS")
    group.add_argument("--encoding", default="bgr8", help="frames sent: bgr8, rgb8, mono8, yuv422, yuv422_yuy2, "
                       f"bayer_rggb8 (and the other Bayer patterns) or {', '.join(COMPRESSED)} (compressed transport)")
    group.add_argument("--warmup", type=float, default=3.0, help="seconds of frames before measuring")
    group.add_argument("--reliable", action="store_true", help="reliable on both ends (camera and tracker)")
    group.add_argument("--dds-profile", choices=("camera", "none"), default="camera",
                       help="camera: both processes get the camera DDS profile; none: Fast DDS's defaults")
    group.add_argument("--domain", type=int, default=-1, help="ROS_DOMAIN_ID of the bench (default: from the pid)")
