"""``flock up`` and ``flock run-trial``: the ROS 2 graph from the command line.

- ``flock up --robots 10 --world obs1 --backend batch|pybullet`` starts the simulator, the trial
  manager and the LD nodes (three processes, see ``flock_bringup.graph``) and stays up, supervised (a process
  that exits is restarted), until Ctrl-C, SIGTERM or SIGHUP.
- ``flock run-trial ...`` runs one trial through a running graph (found on the current
  ROS_DOMAIN_ID), or brings one up for the trial, prints the result and can draw it (``--plot``)
  from the poses recorded in its MCAP bag. A trial refused, or a graph that stops answering (the
  trial manager or the simulator gone: ``GraphLost`` after ``lost_after`` s), is one error line, status 1.

``flock bench ros`` (a trial through a fresh graph, timed) lives in ``flock_bench.bench``.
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
from typing import TYPE_CHECKING, Callable

from flock_bringup.graph_options import add_graph_options, check_world, graph_config
from flock_bringup.signals import Terminated
from flock_cli.options import FORMATTER, add_ld_options, load_trial_params
from flocking_core.trial.task import F_DEFAULT_THETA

if TYPE_CHECKING:
    from flock_bringup.graph import Graph
    from flock_bringup.supervisor import Supervisor
    from flocking_core.ld.params import LDParams
    from trial_manager.client import TrialOutcome


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``up`` and ``run-trial`` sub-commands."""
    up = sub.add_parser("up", help="bring up the simulated swarm as a ROS 2 graph; Ctrl-C stops it",
                        formatter_class=FORMATTER,
                        description="Start the simulator, the trial manager and one LD node per robot (three "
                        "processes) on the current ROS_DOMAIN_ID and stay up until interrupted.")
    up.add_argument("--world", default="obs1", metavar="NAME|PATH")
    add_graph_options(up)
    up.add_argument("--record-dir", default="", help="record each trial as an MCAP bag here (+ results.jsonl)")
    up.set_defaults(func=cmd_up)

    run = sub.add_parser("run-trial", help="run one trial through the ROS graph (a running one, or one brought up)",
                         formatter_class=FORMATTER)
    run.add_argument("--world", default="obs1", metavar="NAME|PATH")
    run.add_argument("--theta", type=float, default=F_DEFAULT_THETA, help="failure probability per robot per 1 s")
    run.add_argument("--seed", type=int, default=1)
    run.add_argument("--timeout", type=float, default=600.0, help="simulated seconds before the trial times out")
    add_ld_options(run)
    add_graph_options(run)
    run.add_argument("--record-dir", default="", help="where a graph brought up here records the trial")
    run.add_argument("--bring-up", action="store_true", help="always bring up a graph of its own")
    run.add_argument("--find-timeout", type=float, default=3.0, help="seconds to look for a running graph")
    run.add_argument("--plot", metavar="FILE.png", help="draw the trial from its bag")
    run.add_argument("--json", action="store_true", help="print the result as one JSON object")
    run.set_defaults(func=cmd_run_trial)


def cmd_up(args: argparse.Namespace) -> int:
    """Run ``flock up``: bring the graph up, supervise it until Ctrl-C/SIGTERM; 1 if a process is given up."""
    from flock_bringup.graph import Graph
    from trial_manager.client import TrialClient

    check_world(args.world)
    record = str(Path(args.record_dir).resolve()) if args.record_dir else ""
    graph = Graph(graph_config(args, args.world, record)).start()
    try:
        with TrialClient() as client:
            client.wait_ready(timeout=120.0)
            names = client.robots()
        print(f"flock up: {len(names)} robots in {args.world}, backend {args.backend}, {args.mode}; "
              f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}; Ctrl-C stops the graph",
              file=sys.stderr, flush=True)
        return supervise(graph, "flock up")
    except KeyboardInterrupt as stop:
        print("flock up: stopping", file=sys.stderr)
        if isinstance(stop, Terminated):
            raise  # flock exits 128 + signum
        return 0
    finally:
        graph.stop()


def supervise(graph: Graph | Supervisor, program: str, wait: Callable[[float], object] = time.sleep) -> int:
    """Watch ``graph`` (its supervisor restarts what exits) until interrupted; 1 when a process was given up.

    ``wait(s)`` passes the time between checks (e.g. spinning a client that reports on the graph).
    """
    while True:
        lost = graph.given_up()
        if lost:
            print(f"{program}: {', '.join(lost)} keep(s) failing at start-up; stopping", file=sys.stderr)
            return 1
        wait(0.5)


def trial_errors() -> tuple[type[BaseException], ...]:
    """Return the errors of a trial through the graph that ``flock run-trial`` reports with status 1."""
    from trial_manager import client

    lost = getattr(client, "GraphLost", None)  # trial_manager.client.GraphLost: no status for lost_after s
    return (TimeoutError, client.TrialRejected, *([lost] if isinstance(lost, type) else []))


def cmd_run_trial(args: argparse.Namespace) -> int:
    """Run ``flock run-trial``: one trial through a running graph or one brought up for it."""
    check_world(args.world)
    params = load_trial_params(args) if (args.params or args.set) else None
    try:
        outcome, started = _run_trial(args, params)
    except trial_errors() as error:
        print(f"flock run-trial: error: {error}", file=sys.stderr)
        return 1
    summary = {"world": args.world, "seed": args.seed, "theta": args.theta, "T": outcome.T, "D": outcome.D,
               "I": outcome.I, "C": outcome.C, "completed": outcome.completed, "failures": outcome.failures,
               "wall_s": outcome.wall_s, "bag_path": outcome.bag_path, "graph": "started" if started else "running",
               "sensing": outcome.pose_source, "true_C": None if math.isnan(outcome.true_C) else outcome.true_C,
               "tracking": outcome.tracking, "reposition": outcome.reposition}
    if args.json:
        print(json.dumps(summary))
    else:
        print_outcome(args, outcome, summary["graph"])
    if args.plot:
        _plot(args, outcome)
        print(f"picture     {args.plot}")
    return 0


def _run_trial(args: argparse.Namespace, params: LDParams | None) -> tuple[TrialOutcome, bool]:
    """Run the trial; the outcome and whether a graph was brought up (and stopped again) for it."""
    from flock_bringup.graph import Graph
    from trial_manager.client import TrialClient

    graph = None
    record = args.record_dir or ""
    with TrialClient(timeout=30.0) as client:
        running = client.action.wait_for_server(timeout_sec=args.find_timeout)
        if running and args.bring_up:
            raise ValueError("--bring-up: a graph is already running on this ROS_DOMAIN_ID (stop it or use another id)")
        if not running:
            if args.plot and not record:
                record = tempfile.mkdtemp(prefix="flock_trial_")
            graph = Graph(graph_config(args, args.world, str(Path(record).resolve()) if record else "")).start()
        try:
            if graph is not None:
                client.wait_ready(timeout=120.0)
            outcome = client.run_trial(world=goal_world(args.world), theta=args.theta, seed=args.seed,
                                       timeout=args.timeout, params=params)
        finally:
            if graph is not None:
                graph.stop()
    return outcome, graph is not None


def goal_world(world: str) -> str:
    """Return ``world`` as a goal names it: a world file by its absolute path (the trial manager has another cwd)."""
    return os.path.abspath(world) if os.path.splitext(world)[1] in (".yaml", ".yml") else world


def print_outcome(args: argparse.Namespace, outcome: TrialOutcome, graph: str) -> None:
    """Print a graph trial's result as text; ``graph`` is "started" or "running"."""
    print(f"world {args.world}  seed {args.seed}  theta {args.theta}  ({graph} graph)")
    print(f"cost C      {outcome.C:.3f}   ({'completed' if outcome.completed else 'timed out'})")
    print(f"T {outcome.T:.1f} s   D {outcome.D:.2f} m   I {outcome.I:.2f} m   failures {outcome.failures}")
    print(f"wall        {outcome.wall_s:.2f} s  (realtime factor {outcome.T / max(outcome.wall_s, 1e-9):.1f})")
    print(f"sensing     {outcome.pose_source or 'unknown'}" + (
        f"   (from ground truth: C {outcome.true_C:.3f})" if not math.isnan(outcome.true_C) else ""))
    if outcome.tracking and "tracker" in outcome.pose_source:  # scored from ground truth: nothing tracked
        track = outcome.tracking
        print(f"tracking    {track['frames']} frames, {track['id_switches']} ID switches, "
              f"{track['tracks_lost']} tracks lost, position RMSE {track['position_rmse_mm']:.1f} mm")
    if outcome.reposition and outcome.reposition.get("mode") == "drive":
        print(f"reposition  driven in {outcome.reposition.get('elapsed_s', math.nan):.1f} s, worst "
              f"{outcome.reposition.get('max_position_error_m', math.nan) * 100:.1f} cm")
    if outcome.bag_path:
        print(f"bag         {outcome.bag_path}")
    if outcome.message:
        print(f"notes       {outcome.message}")


def _plot(args: argparse.Namespace, outcome: TrialOutcome) -> None:
    """Draw the trial to ``args.plot`` from its bag."""
    from flock_cli.plots import plot_bag_trial, trial_title

    if not outcome.bag_path:
        raise ValueError("--plot needs the trial's bag: start the graph with --record-dir (flock up) or let "
                         "run-trial bring one up")
    title = trial_title(f"{args.world} (ROS graph)", args.theta, args.seed, outcome)
    plot_bag_trial(outcome, args.world, len(outcome.robots), title, args.plot)
