"""``flock bench tracker``: the overhead camera pipeline scored against simulated ground truth.

Trials of a world are simulated with the batch engine (``TrialSpec(record=True)``, 10 Hz), the
trajectories interpolated to the camera rate (``--speed`` s replays them s times faster: the robots move
s times farther between frames), each frame rendered (``flocking_core.vision.render.Renderer``) and
detected (``flocking_core.vision.detect``), or with ``--detections truth`` the ground truth projected
into the camera with pixel noise and mapped back through the calibration; then tracked
(``PositionTracker``, a fresh one per trial, initialised from the start poses) and scored
(``TrackingScorer``). Frames/s and latency cover detection + world mapping + tracking (one thread), not
rendering (the camera's job). ``--sweep`` measures the ID-switch rate over speeds and frame rates. ``--ros``
runs the real tracker node on frames from a camera process instead (``flock_bench.tracker_ros``).
"""
from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Iterator

import numpy as np

from flock_bench.tracker_ros import add_ros_arguments, bench_tracker_ros

if TYPE_CHECKING:  # the vision stack (OpenCV, motmetrics) is imported when the bench runs, not with the CLI
    from flocking_core.vision.camera import CameraModel
    from flocking_core.vision.metrics import TrackingScorer
    from flocking_core.vision.track import TrackerConfig

MODES = ("position", "aruco")
Detector = Callable[[np.ndarray, np.ndarray, int], "tuple[np.ndarray, np.ndarray | None] | None"]


@dataclass(frozen=True)
class Clip:
    """Camera-rate ground truth of one trial: t (F,) s, poses (F, n, 3) m/rad, velocities (F, n, 3) /s."""

    t: np.ndarray
    poses: np.ndarray
    velocities: np.ndarray


def simulate(world: str, seconds: float, seed: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Yield recorded trials (time (S,) s, poses (S, n, 3)) of ``world`` until ``seconds`` s in all."""
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec

    engine = BatchEngine(world)
    left = seconds
    while left >= 0.5:  # a shorter remainder is not worth a trial
        result = engine.run([TrialSpec(seed=seed, timeout=min(left, 600.0), record=True)])[0]
        trajectory = result.trajectory
        assert trajectory is not None
        yield trajectory.time, trajectory.poses
        left -= float(trajectory.time[-1])
        seed += 1


def camera_clip(time_s: np.ndarray, poses: np.ndarray, fps: float, speed: float = 1.0) -> Clip:
    """Interpolate a trajectory to ``fps`` frames/s, replayed ``speed`` times faster (heading unwrapped)."""
    t = np.arange(0.0, float(time_s[-1]) / speed, 1.0 / fps)
    sim = t * speed
    unwrapped = poses.copy()
    unwrapped[:, :, 2] = np.unwrap(poses[:, :, 2], axis=0)
    out = np.empty((len(t),) + poses.shape[1:])
    for k in range(poses.shape[1]):
        for c in range(3):
            out[:, k, c] = np.interp(sim, time_s, unwrapped[:, k, c])
    velocities = np.gradient(out, t, axis=0) if len(t) > 1 else np.zeros_like(out)
    out[:, :, 2] = (out[:, :, 2] + math.pi) % (2.0 * math.pi) - math.pi
    return Clip(t, out, velocities)


def truth_detector(camera: CameraModel, mode: str, noise_px: float, height: float, seed: int) -> Detector:
    """Detect by projecting the true marker centres and a point 5 cm ahead, plus Gaussian pixel noise."""
    from flocking_core.vision.camera import Calibration
    from flocking_core.vision.detect import Detection, to_world

    rng = np.random.default_rng(seed)
    calibration = Calibration.from_camera(camera)

    def detect(poses: np.ndarray, _velocities: np.ndarray, _frame: int) -> tuple[np.ndarray, np.ndarray | None]:
        ahead = poses[:, :2] + 0.05 * np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])
        points = np.vstack([poses[:, :2], ahead])
        uv = camera.project(np.column_stack([points, np.full(len(points), height)]))
        uv = uv + rng.normal(0.0, noise_px, uv.shape)
        n = len(poses)
        step = uv[n:] - uv[:n]
        found = [Detection(float(u), float(v), math.atan2(s[1], s[0]), k if mode == "aruco" else -1, 0.0)
                 for k, ((u, v), s) in enumerate(zip(uv[:n], step))]
        order = rng.permutation(n)
        world, ids = to_world([found[k] for k in order], calibration, height)
        return world, ids if mode == "aruco" else None

    return detect


def render_detector(world: str, camera: CameraModel, mode: str, fps: float,
                    seed: int) -> tuple[Detector, Callable[[], float]]:
    """Render each frame and detect it (the tracker node's detector); also return the render time so far (s)."""
    from flocking_core.ld.robot import load_robot
    from flocking_core.vision.camera import Calibration
    from flocking_core.vision.detect import make_detector
    from flocking_core.vision.render import RenderConfig, Renderer
    from flocking_core.world.layout import load_world

    config = RenderConfig(marker_mode=mode, fps=fps, seed=seed)
    renderer = Renderer(load_world(world), load_robot("moorebot"), camera, config)
    detect_frame = make_detector(mode, Calibration.from_camera(camera), float(config.marker_height))
    spent = [0.0]

    def detect(poses: np.ndarray, velocities: np.ndarray, frame: int) -> tuple[np.ndarray, np.ndarray | None] | None:
        start = time.perf_counter()
        image = renderer.render(poses, velocities, frame)
        spent[0] += time.perf_counter() - start
        if image is None:
            return None
        return detect_frame(image)

    return detect, lambda: spent[0]


def run_clip(clip: Clip, detector: Detector, config: TrackerConfig, scorer: TrackingScorer,
             latencies: list[float], render_s: Callable[[], float]) -> None:
    """Track one clip from its start poses, scoring every delivered frame.

    Per-frame latency (s, detection to track, rendering time ``render_s()`` excluded) is appended.
    """
    from flocking_core.vision.track import PositionTracker

    tracker = PositionTracker(clip.poses[0], config, t0=float(clip.t[0]))
    for f, (t, poses) in enumerate(zip(clip.t, clip.poses)):
        start = time.perf_counter() - render_s()
        seen = detector(poses, clip.velocities[f], f)
        if seen is None:  # a dropped frame: nothing to track or score
            continue
        frame = tracker.update(float(t), seen[0], seen[1])
        latencies.append(time.perf_counter() - render_s() - start)
        scorer.add(poses, frame)


def bench_mode(args: argparse.Namespace, trials: list[tuple[np.ndarray, np.ndarray]], mode: str, fps: float,
               speed: float) -> dict[str, Any]:
    """Run every recorded trial through one marker mode; return its scores and timings.

    The tracker's max speed is ``--max-speed`` times ``speed``, its gate at least that speed's travel
    in one frame (exactly ``--gate`` with ``--fixed-gate``).
    """
    from flocking_core.vision.camera import CameraModel
    from flocking_core.vision.metrics import TrackingScorer
    from flocking_core.vision.track import TrackerConfig

    camera = CameraModel.default()
    source = args.detections
    render_s: Callable[[], float] = lambda: 0.0  # noqa: E731
    if source == "render":
        detector, render_s = render_detector(args.world, camera, mode, fps, args.seed)
    else:
        detector = truth_detector(camera, mode, args.noise_px, args.marker_height, args.seed)
    max_speed = args.max_speed * speed
    gate = args.gate if args.fixed_gate else max(args.gate, max_speed / fps)
    config = TrackerConfig(gate_m=gate, coast_s=args.coast, max_speed=max_speed)
    scorer: TrackingScorer | None = None
    latencies: list[float] = []
    seconds = 0.0
    for time_s, poses in trials:
        clip = camera_clip(time_s, poses, fps, speed)
        scorer = scorer or TrackingScorer(poses.shape[1])
        run_clip(clip, detector, config, scorer, latencies, render_s)
        seconds += float(clip.t[-1])
    assert scorer is not None
    wall = sum(latencies)
    ms = np.array(latencies) * 1000.0
    score = scorer.score().as_dict()
    minutes = seconds / 60.0
    figures = {"mode": mode, "detections": source, "fps_camera": fps, "speed": speed, "gate_m": gate,
               "camera_s": round(seconds, 2),
               **score, "id_switches_per_min": score["id_switches"] / minutes if minutes else math.nan,
               "frames_per_s": len(latencies) / wall if wall else math.nan,
               "latency_ms_p50": float(np.percentile(ms, 50)), "latency_ms_p99": float(np.percentile(ms, 99)),
               "render_ms_mean": 1000.0 * render_s() / max(len(latencies), 1)}
    print(f"  {mode:8s} {source:6s} {fps:4.0f} fps x{speed:g}: RMSE {score['position_rmse_mm']:.2f} mm "
          f"{score['heading_rmse_deg']:.2f} deg, {score['id_switches']} ID switches, MOTA {score['mota']:.4f}, "
          f"IDF1 {score['idf1']:.4f}, {score['tracks_lost']} lost, {figures['frames_per_s']:.0f} frames/s, "
          f"p99 {figures['latency_ms_p99']:.1f} ms", flush=True)
    return figures


def bench_tracker(args: argparse.Namespace) -> dict[str, Any]:
    """``flock bench tracker``: both marker modes (or the sweep, or ``--ros``); return the figures for the JSON line."""
    if args.ros:
        args.seconds = 20.0 if args.seconds is None else args.seconds
        return bench_tracker_ros(args)
    args.seconds = 60.0 if args.seconds is None else args.seconds
    if args.seconds <= 0 or args.fps <= 0 or args.speed <= 0:
        raise ValueError("--seconds, --fps and --speed must be positive")
    trials = list(simulate(args.world, args.seconds, args.seed))
    if args.sweep:
        return sweep(args, trials)
    runs = {mode: bench_mode(args, trials, mode, args.fps, args.speed) for mode in args.modes}
    return {"world": args.world, "seconds": args.seconds, "seed": args.seed, **runs}


def sweep(args: argparse.Namespace, trials: list[tuple[np.ndarray, np.ndarray]]) -> dict[str, Any]:
    """Measure ID switches per minute over ``--speeds`` x ``--rates`` for each marker mode."""
    rows = [bench_mode(args, trials, mode, fps, speed)
            for mode in args.modes for fps in args.rates for speed in args.speeds]
    keys = ("mode", "fps_camera", "speed", "gate_m", "camera_s", "id_switches", "id_switches_per_min", "mota", "idf1",
            "tracks_lost", "swapped_track_frames", "position_rmse_mm", "heading_rmse_deg")
    result = {"world": args.world, "seconds": args.seconds, "seed": args.seed, "detections": rows[0]["detections"],
              "rows": [{key: row[key] for key in keys} for row in rows]}
    if args.plot:
        plot_sweep(result["rows"], args.plot, median_speed(trials))
        result["plot"] = args.plot
    return result


def median_speed(trials: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """Median speed (m/s) of the moving robots over the simulated trials (10 Hz trajectories)."""
    speeds = [np.hypot(*np.diff(poses[:, :, :2], axis=0).transpose(2, 0, 1)) / np.diff(time)[:, None]
              for time, poses in trials]
    moving = np.concatenate([s.ravel() for s in speeds])
    return float(np.median(moving[moving > 0.01]))


def plot_sweep(rows: list[dict[str, Any]], path: str, robot_speed: float) -> None:
    """Draw ID switches per minute against robot speed (m/s), one line per frame rate and marker mode."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for mode, style in (("position", "-o"), ("aruco", "--s")):
        for fps in sorted({row["fps_camera"] for row in rows if row["mode"] == mode}):
            cells = sorted((row["speed"], row["id_switches_per_min"]) for row in rows
                           if row["mode"] == mode and row["fps_camera"] == fps)
            ax.plot([robot_speed * s for s, _ in cells], [rate for _, rate in cells], style, ms=4,
                    label=f"{mode}, {fps:g} fps")
    ax.set_xscale("log")
    ax.set_xlabel("median robot speed (m/s), trajectories replayed faster")
    ax.set_ylabel("ID switches per minute")
    ax.set_title("Tracking by position only vs ArUco ids: when identities are confused")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def add_tracker_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``flock bench tracker``."""
    parser.add_argument("--world", default="obs1")
    parser.add_argument("--seconds", type=float, default=None,
                        help="simulated seconds per mode, several trials (default 60; --ros: seconds measured, 20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first trial and of the camera")
    parser.add_argument("--fps", type=float, default=30.0, help="camera frame rate")
    parser.add_argument("--speed", type=float, default=1.0, help="replay speed factor of the trajectories")
    parser.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES), help="marker modes")
    parser.add_argument("--detections", choices=("render", "truth"), default="render",
                        help="render and detect frames, or project ground truth with pixel noise")
    parser.add_argument("--noise-px", type=float, default=0.5, help="pixel noise of --detections truth")
    parser.add_argument("--marker-height", type=float, default=0.0, help="marker plane height (m), truth mode")
    parser.add_argument("--gate", type=float, default=0.15, help="tracker gate (m)")
    parser.add_argument("--fixed-gate", action="store_true", help="do not widen the gate to a frame's travel")
    parser.add_argument("--coast", type=float, default=0.5, help="tracker coast time (s)")
    parser.add_argument("--max-speed", type=float, default=0.5, help="tracker max speed (m/s) at --speed 1")
    parser.add_argument("--sweep", action="store_true", help="ID switches over --speeds x --rates")
    parser.add_argument("--plot", default="", metavar="PNG", help="with --sweep: draw the ID-switch rates here")
    parser.add_argument("--speeds", type=float, nargs="+", default=[1.0, 2.0, 4.0, 8.0, 16.0])
    parser.add_argument("--rates", type=float, nargs="+", default=[10.0, 15.0, 30.0])
    add_ros_arguments(parser)
