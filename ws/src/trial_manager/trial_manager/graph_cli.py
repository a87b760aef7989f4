"""``flock up``, ``flock run-trial`` and ``flock bench ros``: the ROS 2 graph from the command line.

- ``flock up --robots 10 --world obs1 --backend batch|pybullet`` starts the simulator, the trial
  manager and the LD nodes (three processes, see ``trial_manager.graph``) and stays up until Ctrl-C.
- ``flock run-trial ...`` runs one trial through a running graph (found on the current
  ROS_DOMAIN_ID), or brings one up for the trial, prints the result and can draw it (``--plot``)
  from the poses recorded in its MCAP bag.
- ``flock bench ros`` times a 10-robot obs1 trial through a fresh graph in lockstep; its last line
  is JSON with ``realtime_factor``, ``cmd_latency_ms_p50`` and ``cmd_latency_ms_p99``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from ld_flocking.params import PARAM_NAMES
from swarm_sim.backends import BACKENDS

from .task import F_DEFAULT_THETA

FORMATTER = argparse.ArgumentDefaultsHelpFormatter


def _graph_options(parser: argparse.ArgumentParser, world_default: str | None = "obs1") -> None:
    parser.add_argument("--robots", type=int, default=0, help="robots in the graph (0 = the world's count)")
    parser.add_argument("--backend", default="batch", choices=BACKENDS, help="physics backend of the simulator")
    parser.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"),
                        help="lockstep: as fast as the controllers answer; realtime: one cycle per dt of wall time")
    parser.add_argument("--dt", type=float, default=0.1, help="sensory cycle (s)")
    parser.add_argument("--watchdog", type=float, default=2.0,
                        help="stop a robot whose command is this many wall seconds late")
    parser.add_argument("--executor", default="single", choices=("single", "events"),
                        help="executor of the LD nodes' processes")
    parser.add_argument("--ld-processes", type=int, default=1, help="processes sharing the LD nodes")
    parser.add_argument("--compose", action="store_true", help="simulator and trial manager in one process")


def _config(args: argparse.Namespace, world: str, record_dir: str = "", log_dir: str = ""):
    from .graph import GraphConfig

    if args.robots < 0:
        raise ValueError(f"--robots must be non-negative, got {args.robots}")
    if not 0.01 <= args.dt <= 1.0:
        raise ValueError(f"--dt must be in [0.01, 1] s, got {args.dt}")
    if not 0.01 <= args.watchdog <= 600:
        raise ValueError(f"--watchdog must be in [0.01, 600] s, got {args.watchdog}")
    if not 1 <= args.ld_processes <= 64:
        raise ValueError(f"--ld-processes must be in [1, 64], got {args.ld_processes}")
    return GraphConfig(robots=args.robots, world=world, backend=args.backend, mode=args.mode, dt=args.dt,
                       watchdog_timeout=args.watchdog, record_dir=record_dir, executor=args.executor, log_dir=log_dir,
                       ld_processes=args.ld_processes, compose=args.compose)


def _check_world(world: str) -> None:
    from swarm_sim.world import load_world

    load_world(world)  # raises WorldError with the reason


def cmd_up(args: argparse.Namespace) -> int:
    from .client import TrialClient
    from .graph import Graph

    _check_world(args.world)
    record = str(Path(args.record_dir).resolve()) if args.record_dir else ""
    graph = Graph(_config(args, args.world, record)).start()
    try:
        with TrialClient() as client:
            client.wait_ready(timeout=120.0)
            names = client.robots()
        print(f"flock up: {len(names)} robots in {args.world}, backend {args.backend}, {args.mode}; "
              f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}; Ctrl-C stops the graph", file=sys.stderr, flush=True)
        while True:
            dead = graph.failed()
            if dead:
                print(f"flock up: process(es) {', '.join(dead)} exited; stopping", file=sys.stderr)
                return 1
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("flock up: stopping", file=sys.stderr)
        return 0
    finally:
        graph.stop()


def _trial_params(args: argparse.Namespace):
    from .cli import load_trial_params

    return load_trial_params(args) if (args.params or args.set) else None


def read_bag_poses(bag: str):
    """Poses (steps, n, 3) and times (steps,) in s from the start, from a trial's bag (/sim/poses)."""
    import numpy as np
    from rosbags.highlevel import AnyReader

    frames, stamps = [], []
    with AnyReader([Path(bag)]) as reader:
        connections = [c for c in reader.connections if c.topic == "/sim/poses"]
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
            frames.append([(p.position.x, p.position.y, 2.0 * math.atan2(p.orientation.z, p.orientation.w))
                           for p in msg.poses])
    order = np.argsort(stamps, kind="stable")
    times = np.asarray(stamps)[order]
    return np.asarray(frames)[order], times - times[0]


def plot_outcome(outcome, world_name: str, robots: int, title: str, path: str) -> None:
    """Draw a graph trial from its bag with swarm_sim.plot.plot_trial."""
    import dataclasses

    from swarm_sim.plot import plot_trial
    from swarm_sim.world import load_robot, load_world

    poses, times = read_bag_poses(outcome.bag_path)
    world = load_world(world_name)
    if robots and robots != world.robots:
        world = dataclasses.replace(world, robots=robots)
    plot_trial(world, poses, times, outcome.failed_at, outcome.entered_at, load_robot().radius, title, path)


def cmd_run_trial(args: argparse.Namespace) -> int:
    from .client import TrialClient
    from .graph import Graph

    _check_world(args.world)
    params = _trial_params(args)
    graph = None
    record = args.record_dir or ""
    with TrialClient(timeout=30.0) as client:
        running = client.action.wait_for_server(timeout_sec=args.find_timeout)
        if running and args.bring_up:
            raise ValueError("--bring-up: a graph is already running on this ROS_DOMAIN_ID (stop it or use another id)")
        if not running:
            if args.plot and not record:
                record = tempfile.mkdtemp(prefix="flock_trial_")
            graph = Graph(_config(args, args.world, str(Path(record).resolve()) if record else "")).start()
        try:
            if graph is not None:
                client.wait_ready(timeout=120.0)
            outcome = client.run_trial(world=args.world, theta=args.theta, seed=args.seed, timeout=args.timeout,
                                       params=params)
        finally:
            if graph is not None:
                graph.stop()
    summary = {"world": args.world, "seed": args.seed, "theta": args.theta, "T": outcome.T, "D": outcome.D,
               "I": outcome.I, "C": outcome.C, "completed": outcome.completed, "failures": outcome.failures,
               "wall_s": outcome.wall_s, "bag_path": outcome.bag_path, "graph": "started" if graph else "running"}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"world {args.world}  seed {args.seed}  theta {args.theta}  ({summary['graph']} graph)")
        print(f"cost C      {outcome.C:.3f}   ({'completed' if outcome.completed else 'timed out'})")
        print(f"T {outcome.T:.1f} s   D {outcome.D:.2f} m   I {outcome.I:.2f} m   failures {outcome.failures}")
        print(f"wall        {outcome.wall_s:.2f} s  (realtime factor {outcome.T / max(outcome.wall_s, 1e-9):.1f})")
        if outcome.bag_path:
            print(f"bag         {outcome.bag_path}")
    if args.plot:
        if not outcome.bag_path:
            raise ValueError("--plot needs the trial's bag: start the graph with --record-dir (flock up) or let "
                             "run-trial bring one up")
        title = (f"{args.world} (ROS graph), theta={args.theta}, seed={args.seed}: "
                 f"{'completed' if outcome.completed else 'timed out'} at T={outcome.T:.1f} s\n"
                 f"D={outcome.D:.2f} m, I={outcome.I:.2f} m, C={outcome.C:.3f}, {outcome.failures} failed")
        plot_outcome(outcome, args.world, len(outcome.robots), title, args.plot)
        print(f"picture     {args.plot}")
    return 0


def bench_ros(args: argparse.Namespace) -> dict[str, Any]:
    """One trial through a fresh graph in lockstep: simulated seconds per wall second, command latency."""
    from .client import TrialClient
    from .graph import Graph

    _check_world(args.world)
    args.mode = "lockstep"
    graph = Graph(_config(args, args.world)).start()
    try:
        with TrialClient(timeout=60.0) as client:
            client.wait_ready(timeout=120.0)
            client.run_trial(world=args.world, theta=0.0, seed=args.seed + 1000, timeout=5.0)  # warm-up
            client.sim_stats()
            outcome = client.run_trial(world=args.world, theta=args.theta, seed=args.seed, timeout=args.timeout)
            stats = client.sim_stats() or {}
    finally:
        graph.stop()
    return {"realtime_factor": outcome.T / outcome.wall_s, "cmd_latency_ms_p50": stats.get("cmd_latency_ms_p50"),
            "cmd_latency_ms_p99": stats.get("cmd_latency_ms_p99"), "sim_s": outcome.T, "wall_s": outcome.wall_s,
            "cycles": stats.get("cycles"), "go_wait_ms_mean": stats.get("go_wait_ms_mean"),
            "cmd_phase_ms_mean": stats.get("cmd_phase_ms_mean"), "watchdog_stops": stats.get("watchdog_stops"), "world": args.world,
            "robots": len(outcome.robots), "backend": args.backend, "executor": args.executor, "ld_processes": args.ld_processes, "compose": args.compose,
            "cost": outcome.C, "completed": outcome.completed, "cpus": len(os.sched_getaffinity(0))}


def register_bench(sub: argparse._SubParsersAction, handler: Callable[[argparse.Namespace], int]) -> None:
    """``flock bench ros``."""
    ros = sub.add_parser("ros", help="realtime factor and command latency of a trial through the ROS graph (lockstep)",
                         formatter_class=FORMATTER)
    ros.add_argument("--world", default="obs1")
    _graph_options(ros)
    ros.add_argument("--theta", type=float, default=0.0, help="failure probability of the timed trial")
    ros.add_argument("--seed", type=int, default=1)
    ros.add_argument("--timeout", type=float, default=600.0, help="simulated seconds before the trial times out")
    ros.set_defaults(func=handler, target="ros")


def register(sub: argparse._SubParsersAction) -> None:
    up = sub.add_parser("up", help="bring up the simulated swarm as a ROS 2 graph; Ctrl-C stops it",
                        formatter_class=FORMATTER,
                        description="Start the simulator, the trial manager and one LD node per robot (three "
                        "processes) on the current ROS_DOMAIN_ID and stay up until interrupted.")
    up.add_argument("--world", default="obs1", metavar="NAME|PATH")
    _graph_options(up)
    up.add_argument("--record-dir", default="", help="record each trial as an MCAP bag here (+ results.jsonl)")
    up.set_defaults(func=cmd_up)

    run = sub.add_parser("run-trial", help="run one trial through the ROS graph (a running one, or one brought up)",
                         formatter_class=FORMATTER)
    run.add_argument("--world", default="obs1", metavar="NAME|PATH")
    run.add_argument("--theta", type=float, default=F_DEFAULT_THETA, help="failure probability per robot per 1 s")
    run.add_argument("--seed", type=int, default=1)
    run.add_argument("--timeout", type=float, default=600.0, help="simulated seconds before the trial times out")
    run.add_argument("--params", metavar="FILE.yaml", help=f"LD parameters (a YAML mapping of {', '.join(PARAM_NAMES)})")
    run.add_argument("--set", nargs="+", default=[], metavar="NAME=VALUE", help="override single LD parameters")
    _graph_options(run)
    run.add_argument("--record-dir", default="", help="where a graph brought up here records the trial")
    run.add_argument("--bring-up", action="store_true", help="always bring up a graph of its own")
    run.add_argument("--find-timeout", type=float, default=3.0, help="seconds to look for a running graph")
    run.add_argument("--plot", metavar="FILE.png", help="draw the trial from its bag")
    run.add_argument("--json", action="store_true", help="print the result as one JSON object")
    run.set_defaults(func=cmd_run_trial)
