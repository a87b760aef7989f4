"""``flock bench markers``: both marker modes under a lab's viewing conditions, scored against ground truth.

Each named condition of a conditions file (``flocking_core/vision/conditions/lab_conditions.yaml``:
camera height, tilt and lens, tiled and scuffed floor, dim and changing light, blur, Bayer noise,
JPEG, an arm crossing) is rendered from simulated trials of a world, detected by the tracker node's
detector (``vision.detect.make_detector``) and tracked and scored exactly as ``flock bench tracker``
does (its ``simulate``, ``camera_clip`` and ``run_clip``). Besides the tracking scores: the detection
rate (robot-frames with a detection within 5 cm, over the robots the occluder does not touch), false
blobs (detections farther than 5 cm from every robot), robot-frames the occluder touches or adjoins, tracks lost
with and without the occluder to explain it (a robot touched by it within the last ``coast + 1 s``),
and the detector's time per frame (median, ms; rendering excluded).
"""
from __future__ import annotations

import argparse
import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from flock_bench.tracker import MODES, Detector, camera_clip, run_clip, simulate

if TYPE_CHECKING:
    from flocking_core.vision.conditions import Condition

MATCH_M = 0.05  # a detection within this of a robot's marker centre is that robot's


def occluded(renderer: Any, poses: np.ndarray, frame: int) -> np.ndarray:
    """Return (n,) whether the occluder touches or adjoins robot k's marker at ``frame``.

    Adjoins: within half a marker radius and 3 px of the disc's edge, where the blurred edges of a
    bright arm and a marker merge into one blob.
    """
    import cv2

    polygon = renderer.occluder(frame)
    if polygon is None:
        return np.zeros(len(poses), dtype=bool)
    height = renderer.config.marker_height
    uv = renderer.camera.project(np.column_stack([poses[:, :2], np.full(len(poses), height)]))
    reach = [1.5 * renderer.config.geometry.disc_radius / renderer.metres_per_pixel(u, v) + 3.0 for u, v in uv]
    contour = polygon.reshape(-1, 1, 2).astype(np.float32)
    return np.array([cv2.pointPolygonTest(contour, (float(u), float(v)), True) > -r for (u, v), r in zip(uv, reach)])


class Tally:
    """Counts of one condition and mode: detections, misses, false blobs, occluded robots, detector times."""

    def __init__(self, n: int) -> None:
        self.found = self.visible = self.false = self.hidden = 0
        self.times: list[float] = []
        self.now = np.zeros(n, dtype=bool)  # robots the occluder touches in the current frame
        self.last_hidden = np.full(n, -math.inf)

    def add(self, truth: np.ndarray, world: np.ndarray, hidden: np.ndarray, t: float) -> None:
        """Count one frame's detections ``world`` (m, 3) against the robots' poses ``truth`` (n, 3)."""
        self.now = hidden
        self.last_hidden[hidden] = t
        self.hidden += int(hidden.sum())
        if len(world) == 0:
            self.visible += int((~hidden).sum())
            return
        dist = np.hypot(truth[:, None, 0] - world[None, :, 0], truth[:, None, 1] - world[None, :, 1])
        near = dist.min(axis=1) <= MATCH_M
        self.visible += int((~hidden).sum())
        self.found += int((near & ~hidden).sum())
        self.false += int((dist.min(axis=0) > MATCH_M).sum())


def condition_detector(world_name: str, condition: Condition, mode: str, fps: float, seed: int, times: list[float],
                       tally: Tally) -> tuple[Detector, Any, Any]:
    """Return the detector (renders, detects, counts) of ``condition`` in ``mode``, its renderer and camera."""
    from flocking_core.ld.robot import load_robot
    from flocking_core.vision.camera import Calibration
    from flocking_core.vision.detect import make_detector
    from flocking_core.vision.render import Renderer
    from flocking_core.world.layout import load_world

    world = load_world(world_name)
    camera = condition.camera.camera(world.arena_side)
    config = condition.render_config(mode, fps, seed)
    renderer = Renderer(world, load_robot("moorebot"), camera, config)
    detect_frame = make_detector(mode, Calibration.from_camera(camera), float(config.marker_height),
                                 config.geometry.aruco_dictionary, geometry=config.geometry)
    spent = [0.0]

    def detect(poses: np.ndarray, velocities: np.ndarray, frame: int) -> tuple[np.ndarray, np.ndarray | None] | None:
        start = time.perf_counter()
        image = renderer.render(poses, velocities, frame)
        hidden = occluded(renderer, poses, frame)
        spent[0] += time.perf_counter() - start
        if image is None:
            return None
        start = time.perf_counter()
        seen = detect_frame(image)
        times.append(time.perf_counter() - start)
        tally.add(poses, seen[0], hidden, frame / fps)
        return seen

    return detect, renderer, lambda: spent[0]


def scorer_for(n: int, tally: Tally, coast_s: float) -> Any:
    """Return a TrackingScorer that also counts tracks lost where no occluder explains it."""
    from flocking_core.vision.metrics import TrackingScorer
    from flocking_core.vision.track import LOST

    class Scorer(TrackingScorer):
        """TrackingScorer + lost tracks without the occluder having touched the robot lately."""

        unexplained = 0
        was_lost = np.zeros(n, dtype=bool)

        def add(self, truth: np.ndarray, frame: Any) -> None:
            """Score one frame, counting LOST transitions of robots the occluder did not touch lately."""
            lost = np.asarray(frame.state) == LOST
            recent = frame.t - tally.last_hidden <= coast_s + 1.0
            self.unexplained += int((lost & ~self.was_lost & ~recent).sum())
            self.was_lost = lost
            super().add(truth, frame)

    return Scorer(n)


def bench_condition(args: argparse.Namespace, trials: list[tuple[np.ndarray, np.ndarray]], condition: Condition,
                    mode: str) -> dict[str, Any]:
    """Run the trials through one condition and mode; return its figures."""
    from flocking_core.vision.track import TrackerConfig

    n = trials[0][1].shape[1]
    tally, times = Tally(n), list[float]()
    detector, _, render_s = condition_detector(args.world, condition, mode, args.fps, args.seed, times, tally)
    config = TrackerConfig(gate_m=max(args.gate, args.max_speed / args.fps), coast_s=args.coast,
                           max_speed=args.max_speed)
    scorer = scorer_for(n, tally, args.coast)
    latencies: list[float] = []
    for time_s, poses in trials:
        run_clip(camera_clip(time_s, poses, args.fps), detector, config, scorer, latencies, render_s)
    score = scorer.score().as_dict()
    figures = {"condition": condition.name, "mode": mode, **score,
               "tracks_lost_unexplained": scorer.unexplained,
               "detection_rate": tally.found / tally.visible if tally.visible else math.nan,
               "false_blobs": tally.false, "occluded_robot_frames": tally.hidden,
               "detect_ms_p50": float(np.median(times) * 1000.0) if times else math.nan}
    print(f"  {condition.name:16s} {mode:8s}: RMSE {score['position_rmse_mm']:.2f} mm {score['heading_rmse_deg']:.2f} "
          f"deg, {score['id_switches']} ID switches, {score['tracks_lost']} lost "
          f"({scorer.unexplained} unexplained), detected {100 * figures['detection_rate']:.1f} %, "
          f"{tally.false} false blobs, {tally.hidden} occluded, {figures['detect_ms_p50']:.1f} ms", flush=True)
    return figures


def bench_markers(args: argparse.Namespace) -> dict[str, Any]:
    """``flock bench markers``: every chosen condition in both modes; return the rows for the JSON line."""
    from flocking_core.vision.conditions import load_conditions

    if args.seconds <= 0 or args.fps <= 0:
        raise ValueError("--seconds and --fps must be positive")
    conditions = load_conditions(args.file or None)
    names = args.conditions or list(conditions)
    unknown = [name for name in names if name not in conditions]
    if unknown:
        raise ValueError(f"unknown condition(s) {', '.join(unknown)} (known: {', '.join(conditions)})")
    trials = list(simulate(args.world, args.seconds, args.seed))
    rows = [bench_condition(args, trials, conditions[name], mode) for name in names for mode in args.modes]
    return {"world": args.world, "seconds": args.seconds, "seed": args.seed, "fps": args.fps, "rows": rows}


def add_markers_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``flock bench markers``."""
    parser.add_argument("--world", default="obs1")
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per condition and mode")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first trial and of the camera")
    parser.add_argument("--fps", type=float, default=30.0, help="camera frame rate")
    parser.add_argument("--conditions", nargs="+", default=[], metavar="NAME", help="conditions (default: all)")
    parser.add_argument("--file", default="", metavar="YAML", help="conditions file (default: the shipped one)")
    parser.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES), help="marker modes")
    parser.add_argument("--gate", type=float, default=0.15, help="tracker gate (m)")
    parser.add_argument("--coast", type=float, default=0.5, help="tracker coast time (s)")
    parser.add_argument("--max-speed", type=float, default=0.5, help="tracker max speed (m/s)")
