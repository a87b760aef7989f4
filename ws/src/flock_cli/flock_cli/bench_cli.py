"""``flock bench TARGET``: the benchmarks' options and their figures, printed as one JSON line (the last)."""
from __future__ import annotations

import argparse
import json
from typing import Any, Callable

from flock_bench.bench import bench_engine, bench_optimize, bench_ros
from flock_bench.containers import add_arguments as add_container_arguments
from flock_bench.containers import bench_containers
from flock_bench.lan import add_arguments as add_lan_arguments
from flock_bench.lan import bench_lan
from flock_bench.markers import add_markers_arguments, bench_markers
from flock_bench.reposition import add_arguments as add_reposition_arguments
from flock_bench.reposition import bench_reposition
from flock_bench.scale import add_arguments as add_scale_arguments
from flock_bench.scale import bench_scale
from flock_bench.scout import add_arguments as add_scout_arguments
from flock_bench.scout import bench_scout
from flock_bench.tracker import add_tracker_arguments, bench_tracker
from flock_bringup.graph_options import add_graph_options
from flock_cli.options import FORMATTER
from flocking_core.trial.task import F_DEFAULT_THETA


def _engine(args: argparse.Namespace) -> dict[str, Any]:
    """``flock bench engine``."""
    if args.batch < 1 or args.repeats < 1:
        raise ValueError("--batch and --repeats must be at least 1")
    return bench_engine(args.world, args.batch, args.theta, args.repeats, args.threads, engine_kind=args.engine)


def _optimize(args: argparse.Namespace) -> dict[str, Any]:
    """``flock bench optimize``."""
    if args.workers < 1 or (args.lookahead is not None and args.lookahead < 1):
        raise ValueError("--workers and --lookahead must be at least 1")
    return bench_optimize(args.experiment, args.condition, args.workers, args.lookahead, engine_kind=args.engine)


def cmd_bench(args: argparse.Namespace) -> int:
    """Run ``flock bench TARGET`` and print the target's figures as one JSON line."""
    figures = args.bench_run(args)
    print(json.dumps(figures))
    return 0


def _target(sub: argparse._SubParsersAction, name: str, run: Callable[[argparse.Namespace], dict[str, Any]],
            summary: str) -> argparse.ArgumentParser:
    """Add the bench target ``name``, whose figures ``run(args)`` returns."""
    parser = sub.add_parser(name, help=summary, formatter_class=FORMATTER)
    parser.set_defaults(func=cmd_bench, bench_run=run)
    return parser


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bench`` sub-command: ``engine``, ``optimize``, ``ros``, ``tracker``, ``reposition``, ``lan``."""
    bench = sub.add_parser("bench", help="measure speed and memory; the last line printed is JSON")
    targets = bench.add_subparsers(dest="bench", metavar="TARGET")
    targets.required = True
    engine = _target(targets, "engine", _engine, "robot-steps per second of the batch engine (paper task)")
    engine.add_argument("--world", default="obs2")
    engine.add_argument("--batch", type=int, default=1000, help="trials per batch")
    engine.add_argument("--theta", type=float, default=F_DEFAULT_THETA)
    engine.add_argument("--repeats", type=int, default=3, help="timed batches; medians are printed")
    engine.add_argument("--threads", type=int, default=None)
    engine.add_argument("--engine", choices=("exact", "lanes"), default="exact",
                        help="exact: the default engine (bit-identical results); lanes: BatchEngine(exact=False), "
                             "trials side by side in SIMD lanes (the same results in distribution)")
    optimize = _target(targets, "optimize", _optimize,
                       "wall time of one full optimisation run (one condition, 10 cycles)")
    optimize.add_argument("--experiment", default="paper")
    optimize.add_argument("--condition", default=None, help="the condition whose run 0 is timed (default: the first)")
    optimize.add_argument("--workers", type=int, default=1, help="local worker processes (1: in this process)")
    optimize.add_argument("--lookahead", type=int, default=None,
                          help="race iterations asked per block after epsilon (default: the experiment's)")
    optimize.add_argument("--engine", choices=("exact", "lanes"), default="exact",
                          help="exact: the default engine (bit-identical results); lanes: the lane engine "
                               "(flocking_core.optimize.backends:lane_engine_evaluate)")
    ros = _target(targets, "ros", bench_ros,
                  "realtime factor and command latency of a trial through the ROS graph (lockstep)")
    ros.add_argument("--world", default="", help="world (default: obs1 up to 10 robots, open100 up to 100)")
    add_graph_options(ros)
    ros.add_argument("--theta", type=float, default=0.0, help="failure probability of the timed trial")
    ros.add_argument("--seed", type=int, default=1)
    ros.add_argument("--timeout", type=float, default=600.0, help="simulated seconds before the trial times out")
    tracker = _target(targets, "tracker", bench_tracker,
                      "overhead camera tracker against ground truth: RMSE, ID switches, MOTA, IDF1, frames/s")
    add_tracker_arguments(tracker)
    add_markers_arguments(_target(targets, "markers", bench_markers, "both marker modes under a lab's light, lens, "
                                  "floor, blur, noise, JPEG and an arm (vision/conditions/lab_conditions.yaml)"))
    reposition = _target(targets, "reposition", bench_reposition,
                         "drive the robots from a trial's end poses to the next start poses: time, errors, collisions")
    add_reposition_arguments(reposition)
    containers = _target(targets, "containers", bench_containers, "the swarm in containers: start-up, exactness, a "
                         "killed robot container, CPU and memory per robot container, clean stop")
    add_container_arguments(containers)
    lan = _target(targets, "lan", bench_lan, "lab over an emulated lossy radio LAN (network namespaces; root)")
    add_lan_arguments(lan)
    scout = _target(targets, "scout", bench_scout, "a real-time lab trial with emulated Moorebot Scouts (ROS 1) "
                    "against the same trial on wheels (network namespaces; root)")
    add_scout_arguments(scout)
    scale = _target(targets, "scale", bench_scale,
                    "robot-steps/s of the batch engine against swarm size (10 to 10,000 robots, constant density)")
    add_scale_arguments(scale)
