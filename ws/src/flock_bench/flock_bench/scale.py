"""``flock bench scale``: robot-steps/s of the batch engine against swarm size, at constant density.

World of n robots: an open square arena of side 6.7 m * sqrt(n / 10) (the paper's arena and
robot density at n = 10), start area A of side 1.5 m * sqrt(n / 10) in one corner, goal area B
of the same size in the opposite corner, no obstacles. Each size runs on ``--threads`` threads (1 by
default): one trial from 1,000 robots up, and enough trials (different seeds) below it for about
2,000 robots in all, so that the timing is measurable; each size is timed ``repeats`` times, medians
printed. With more threads than trials (one trial of 2,000 robots or more) the engine runs the
trial's robots in parallel blocks (``BatchEngine``), else a trial a thread. CPU seconds (every
thread's) per robot-step are printed beside the wall-clock rate. The
direct path (the (n, n) distance loops) is timed beside the cell lists up to ``direct_max`` robots,
in the same process, which gives the crossover. The last line printed is JSON.
"""
from __future__ import annotations

import argparse
import math
import statistics
import time
from typing import Any

import numpy as np

from flocking_core.ld.params import LDParams
from flocking_core.trial.task import F_DEFAULT_THETA
from flocking_core.world.layout import World, world_from_dict

BASE_SIDE = 6.7  # m: the paper's arena at 10 robots
BASE_AREA = 1.5  # m: its start and goal areas
BASE_ROBOTS = 10


def scaled_world(robots: int) -> World:
    """Return the open world of ``robots`` robots at the paper's density (see the module docstring)."""
    scale = math.sqrt(robots / BASE_ROBOTS)
    side = round(BASE_SIDE * scale, 3)
    area = round(BASE_AREA * scale, 3)
    return world_from_dict({"name": f"open{robots}", "arena_side": side, "robots": robots,
                            "start_area": {"corner": [0.0, 0.0], "size": area},
                            "goal_area": {"corner": [side - area, side - area], "size": area}},
                           source=f"<scaled world of {robots} robots>")


def time_size(robots: int, cells: bool, timeout: float, repeats: int, seed: int, spread_pairs: int,
              theta: float, threads: int = 1) -> dict[str, Any]:
    """Time trials of ``robots`` robots on ``threads`` threads; returns the medians and the trials' figures."""
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec

    engine = BatchEngine(scaled_world(robots), threads=threads, cells=cells, spread_pairs=spread_pairs)
    engine.run([TrialSpec(seed=seed, timeout=0.5)])  # compile (or load the cache) outside the timing
    count = max(1, 2000 // robots)
    specs = [TrialSpec(params=LDParams.default(), theta=theta, seed=seed + k, timeout=timeout) for k in range(count)]
    rates, walls, cpus = [], [], []
    for _ in range(repeats):
        start, cpu_start = time.perf_counter(), time.process_time()
        results = engine.run(specs)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
        steps = sum(int(round(r.T / engine.dt)) for r in results)
        rates.append(steps * robots / wall)
        walls.append(wall)
        cpus.append(cpu / (steps * robots))
    wall = statistics.median(walls)
    sim = sum(r.T for r in results)
    return {"robots": robots, "cells": cells, "trials": count, "threads": threads,
            "robot_steps_per_s": statistics.median(rates), "cpu_ns_per_robot_step": 1e9 * statistics.median(cpus),
            "realtime_factor": sim / wall, "wall_s_median": wall, "simulated_s": sim,
            "cost": [r.C for r in results][:3],
            "entered": [int((~np.isnan(r.entered_at)).sum()) for r in results][:3]}


def kernel_bytes(robots: int) -> float:
    """Return the bytes per robot of one trial's arrays on the engine's cell path (``simulate_trial``)."""
    from flocking_core.ld.controller import STATE_SIZE
    from flocking_core.world.cells import table_side

    floats = 9 + STATE_SIZE + 5 + 3 + 3 + 2  # poses, commands, state, neighbour slots, 2 sorted grids, snapshot
    ints = 4 + 3  # order, key, near, working; the outputs fail_step, goal_step, path
    buckets = 2 * (table_side(robots) ** 2 + 1) / robots  # the two grids' bucket starts
    return 8.0 * (floats + ints + buckets) + 4  # + 4 flags


def bench_scale(args: argparse.Namespace) -> dict[str, Any]:
    """``flock bench scale``: every size with cell lists (and the direct loops up to --direct-max robots)."""
    rows = []
    for robots in args.robots:
        for cells in (True, False) if robots <= args.direct_max else (True,):
            row = time_size(robots, cells, args.timeout, args.repeats, args.seed, args.spread_pairs, args.theta,
                            args.threads)
            rows.append(row)
            print(f"  {robots:6d} robots, {'cells ' if cells else 'direct'}: {row['robot_steps_per_s'] / 1e6:6.2f} M "
                  f"robot-steps/s, {row['realtime_factor']:8.1f} x real time, "
                  f"{row['cpu_ns_per_robot_step']:6.0f} CPU ns/robot-step", flush=True)
    celled = {row["robots"]: row for row in rows if row["cells"]}
    small, large = min(celled), max(celled)
    return {
        "sizes": rows, "threads": args.threads, "timeout_s": args.timeout, "spread_pairs": args.spread_pairs,
        "theta": args.theta, "repeats": args.repeats,
        "ratio_smallest_over_largest": celled[small]["robot_steps_per_s"] / celled[large]["robot_steps_per_s"],
        "cpu_ratio_largest_over_smallest": (celled[large]["cpu_ns_per_robot_step"]
                                            / celled[small]["cpu_ns_per_robot_step"]),
        "largest_realtime_factor": celled[large]["realtime_factor"], "kernel_bytes_per_robot": kernel_bytes(large),
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``flock bench scale``."""
    parser.add_argument("--robots", type=int, nargs="+", default=[10, 100, 1000, 10000], help="swarm sizes")
    parser.add_argument("--timeout", type=float, default=60.0, help="simulated seconds of each trial")
    parser.add_argument("--repeats", type=int, default=3, help="timings of each size; medians are printed")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--theta", type=float, default=F_DEFAULT_THETA)
    parser.add_argument("--spread-pairs", type=int, default=4096,
                        help="random pairs for the spread I of a cycle (0: every pair, exact; O(n^2))")
    parser.add_argument("--threads", type=int, default=1,
                        help="numba threads; more than a size's trials runs one trial's robots in parallel blocks")
    parser.add_argument("--direct-max", type=int, default=1000, help="also time the direct loops up to this size")
