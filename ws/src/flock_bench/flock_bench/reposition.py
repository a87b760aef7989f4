"""``flock bench reposition``: driving the robots from where a trial left them to the next start poses.

For trial k (seed ``--seed + k``) an LD trial runs on the batch engine (default parameters,
``--theta``) and its last recorded poses are where the robots stopped; the targets are the start
poses of seed + 1. A ``Repositioner`` (flocking_core.lab) then drives them on a physics backend
(``--backend``, 0.1 s steps) from the backend's poses plus Gaussian noise (the tracker: ``--pose-noise``
m, ``--heading-noise`` deg). Counted on the ground truth at every step after the first: collisions
(robot centres closer than 2 radii, or a robot overlapping an obstacle, by more than 1 mm; pairs
and robots in contact at the start, within 1 mm, are left out of the counts and the smallest gaps),
wheel commands beyond the limits, time and final errors. One line per reposition, a summary, and the JSON object last.
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from typing import Any

import numpy as np

CONTACT_SLACK = 1e-3  # m of overlap below which touching is not a collision (contact solvers)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``flock bench reposition``."""
    parser.add_argument("--trials", type=int, default=50, help="trials, each followed by one reposition")
    parser.add_argument("--world", default="obs1")
    parser.add_argument("--backend", choices=("batch", "pybullet"), default="pybullet")
    parser.add_argument("--theta", type=float, default=0.0, help="failure rate of the LD trials")
    parser.add_argument("--pose-noise", type=float, default=0.005, help="tracker position noise, m (std)")
    parser.add_argument("--heading-noise", type=float, default=2.0, help="tracker heading noise, deg (std)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the first trial")
    parser.add_argument("--timeout", type=float, default=90.0, help="reposition timeout, s")


def _gaps(poses: np.ndarray) -> np.ndarray:
    """(n, n) centre distances (m), inf on the diagonal."""
    d = np.hypot(*(poses[:, None, :2] - poses[None, :, :2]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    return d


def drive(world: Any, robot: Any, backend: str, start: np.ndarray, targets: np.ndarray, args: argparse.Namespace,
          rng: np.random.Generator) -> dict[str, Any]:
    """One reposition on a fresh backend; its figures (ground-truth errors, collisions, time)."""
    from flocking_core.lab.config import RepositionConfig
    from flocking_core.lab.grid import clearance
    from flocking_core.lab.reposition import Repositioner
    from flocking_core.physics import make_backend

    dt, r = 0.1, robot.radius
    physics = make_backend(backend, world, robot, dt)
    physics.reset(start)
    noise = np.array([args.pose_noise, args.pose_noise, math.radians(args.heading_noise)])
    repositioner = Repositioner(world, robot, RepositionConfig(timeout_s=args.timeout))
    wall = time.perf_counter()
    repositioner.start(start + rng.normal(0.0, noise, start.shape), targets, 0.0)
    plan_s = time.perf_counter() - wall
    touching = _gaps(start) < 2 * r + CONTACT_SLACK  # in contact at the start
    stuck = clearance(world, start[:, :2]) < r + CONTACT_SLACK
    collisions, over_limit, min_gap, min_room, t = 0, 0, math.inf, math.inf, 0.0
    while not repositioner.done and t < args.timeout + 5.0:
        wheels = repositioner.step(t, physics.poses() + rng.normal(0.0, noise, start.shape))
        over_limit += int((np.abs(wheels) > robot.max_wheel_speed + 1e-12).any())
        physics.step(wheels)
        t += dt
        poses = physics.poses()
        gaps, room = _gaps(poses), clearance(world, poses[:, :2])
        hit = ((gaps < 2 * r - CONTACT_SLACK) & ~touching).any() or ((room < r - CONTACT_SLACK) & ~stuck).any()
        collisions += int(hit)
        min_gap = min(min_gap, float(gaps[~touching].min(initial=math.inf)) - 2 * r)
        min_room = min(min_room, float(room[~stuck].min(initial=math.inf)) - r)
    poses = physics.poses()
    pos_err = np.hypot(*(poses[:, :2] - targets[:, :2]).T)
    head_err = np.degrees(np.abs((poses[:, 2] - targets[:, 2] + math.pi) % (2 * math.pi) - math.pi))
    report = repositioner.report
    return {"success": report.success, "time_s": report.elapsed_s, "message": report.message,
            "position_error_m": float(pos_err.max()), "heading_error_deg": float(head_err.max()),
            "collision_steps": collisions, "over_limit_steps": over_limit, "min_gap_m": min_gap,
            "min_obstacle_gap_m": min_room, "plan_s": plan_s, "orders_tried": repositioner.planner.orders_tried,
            "start_contacts": int(touching.sum() // 2)}


def _summary(runs: list[dict[str, Any]], args: argparse.Namespace, wall: float) -> dict[str, Any]:
    """Sum up every reposition as the JSON figures."""
    times = [run["time_s"] for run in runs if math.isfinite(run["time_s"])] or [math.nan]
    ok = [run for run in runs if run["success"] and run["collision_steps"] == 0]
    return {
        "world": args.world, "backend": args.backend, "theta": args.theta, "trials": len(runs), "seed": args.seed,
        "pose_noise_m": args.pose_noise, "heading_noise_deg": args.heading_noise, "timeout_s": args.timeout,
        "successes": len(ok), "median_time_s": statistics.median(times), "max_time_s": max(times),
        "max_position_error_m": max(run["position_error_m"] for run in runs if run["success"]) if ok else math.nan,
        "max_heading_error_deg": max(run["heading_error_deg"] for run in runs if run["success"]) if ok else math.nan,
        "collision_steps": sum(run["collision_steps"] for run in runs),
        "over_limit_steps": sum(run["over_limit_steps"] for run in runs),
        "min_gap_m": min(run["min_gap_m"] for run in runs),
        "min_obstacle_gap_m": min(run["min_obstacle_gap_m"] for run in runs),
        "max_plan_s": max(run["plan_s"] for run in runs), "wall_s": wall,
        "failures": [f"trial {k}: {run['message']}" for k, run in enumerate(runs) if not run["success"]],
    }


def bench_reposition(args: argparse.Namespace) -> dict[str, Any]:
    """``flock bench reposition``: one LD trial and one reposition per trial; return the JSON figures."""
    from flocking_core.lab.reposition import RepositionError
    from flocking_core.ld.params import LDParams
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec
    from flocking_core.world.geometry import start_poses
    from flocking_core.world.layout import load_robot, load_world

    if args.trials < 1 or args.pose_noise < 0 or args.heading_noise < 0 or args.timeout <= 0:
        raise ValueError("--trials and --timeout must be positive, the noises non-negative")
    world, robot = load_world(args.world), load_robot("moorebot")
    engine = BatchEngine(world, robot)
    rng = np.random.default_rng(args.seed)
    runs: list[dict[str, Any]] = []
    wall = time.perf_counter()
    for k in range(args.trials):
        seed = args.seed + k
        trial = engine.run([TrialSpec(params=LDParams.default(), theta=args.theta, seed=seed, record=True)])[0]
        assert trial.trajectory is not None
        start, targets = trial.trajectory.poses[-1], start_poses(world, robot, seed + 1)
        try:
            run = drive(world, robot, args.backend, start, targets, args, rng)
        except RepositionError as error:
            run = {"success": False, "time_s": math.nan, "message": f"no plan: {error}", "position_error_m": math.nan,
                   "heading_error_deg": math.nan, "collision_steps": 0, "over_limit_steps": 0, "min_gap_m": math.inf,
                   "min_obstacle_gap_m": math.inf, "plan_s": 0.0, "orders_tried": 0, "start_contacts": 0}
        runs.append(run)
        print(f"trial {k} (seed {seed}, {trial.failures} failed): {'ok  ' if run['success'] else 'FAIL'} "
              f"{run['time_s']:5.1f} s, error {run['position_error_m'] * 100:.1f} cm / {run['heading_error_deg']:.1f} "
              f"deg, collisions {run['collision_steps']}, min gap {run['min_gap_m'] * 100:.1f} cm, plan "
              f"{run['plan_s']:.2f} s ({run['orders_tried']} orders) {run['message']}", flush=True)
    result = _summary(runs, args, time.perf_counter() - wall)
    print(f"{result['successes']}/{result['trials']} repositions within tolerance without collision; time median "
          f"{result['median_time_s']:.1f} s, max {result['max_time_s']:.1f} s; max error "
          f"{result['max_position_error_m'] * 100:.1f} cm / {result['max_heading_error_deg']:.1f} deg; "
          f"{result['collision_steps']} collision steps; wall {result['wall_s']:.0f} s", flush=True)
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m flock_bench.reposition [options]``: run the bench, print its JSON last."""
    parser = argparse.ArgumentParser(prog="bench_reposition", description=__doc__.split("\n")[0])
    add_arguments(parser)
    result = bench_reposition(parser.parse_args(argv))
    print(json.dumps(result))
    return 0 if result["successes"] == result["trials"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
