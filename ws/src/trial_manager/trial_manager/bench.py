"""``flock bench ...``: speed and memory figures; each target prints one JSON object last."""
from __future__ import annotations

import argparse
import resource
import statistics
import time
from typing import Any, Callable

from ld_flocking.params import LDParams

from .task import F_DEFAULT_THETA


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far (MiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def bench_engine(world: str = "obs2", batch: int = 1000, theta: float = F_DEFAULT_THETA, repeats: int = 3,
                 threads: int | None = None, seed: int = 0) -> dict[str, Any]:
    """Time the batch engine on ``batch`` trials with default parameters; medians over ``repeats``."""
    from .engine import BatchEngine, TrialSpec

    engine = BatchEngine(world, threads=threads)
    engine.run([TrialSpec(seed=seed, timeout=1.0)])  # compile (or load the cache) outside the timing
    specs = [TrialSpec(params=LDParams.default(), theta=theta, seed=seed + k) for k in range(batch)]
    rates, trial_rates, walls = [], [], []
    for _ in range(repeats):
        start = time.perf_counter()
        results = engine.run(specs)
        wall = time.perf_counter() - start
        robot_steps = sum(int(round(r.T / engine.dt)) for r in results) * engine.world.robots
        rates.append(robot_steps / wall)
        trial_rates.append(batch / wall)
        walls.append(wall)
        print(f"  {batch} trials in {wall:.2f} s: {robot_steps / wall / 1e6:.2f} M robot-steps/s", flush=True)
    import numba

    return {
        "robot_steps_per_s": statistics.median(rates), "trials_per_s": statistics.median(trial_rates),
        "wall_s_median": statistics.median(walls), "peak_rss_mb": peak_rss_mb(), "batch": batch,
        "robots": engine.world.robots, "world": engine.world.name, "theta": theta, "repeats": repeats,
        "threads": threads or numba.get_num_threads(),
        "mean_trial_s": statistics.fmean(r.T for r in results),
    }


def register(sub: argparse._SubParsersAction, handler: Callable[[argparse.Namespace], int]) -> None:
    engine = sub.add_parser("engine", help="robot-steps per second of the batch engine (paper task)",
                            formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    engine.add_argument("--world", default="obs2")
    engine.add_argument("--batch", type=int, default=1000, help="trials per batch")
    engine.add_argument("--theta", type=float, default=F_DEFAULT_THETA)
    engine.add_argument("--repeats", type=int, default=3, help="timed batches; medians are printed")
    engine.add_argument("--threads", type=int, default=None)
    engine.set_defaults(func=handler, target="engine")
    optimize = sub.add_parser("optimize", help="wall time of one full optimisation run (one condition, 10 cycles)",
                              formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    optimize.add_argument("--experiment", default="paper")
    optimize.set_defaults(func=handler, target="optimize")


def run(args: argparse.Namespace) -> dict[str, Any]:
    if args.target == "ros":
        from .graph_cli import bench_ros

        return bench_ros(args)
    if args.target == "engine":
        if args.batch < 1 or args.repeats < 1:
            raise ValueError("--batch and --repeats must be at least 1")
        return bench_engine(args.world, args.batch, args.theta, args.repeats, args.threads)
    from .optimize.cli import bench_optimize

    return bench_optimize(args.experiment)
