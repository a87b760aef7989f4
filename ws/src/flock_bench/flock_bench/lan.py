"""``flock bench lan``: the lab over an emulated radio LAN (``Lan``): loss, link cuts, a lost discovery server.

Figures (the last line printed is one JSON object; progress goes to stderr):
- ``conditions``: loss-free and ``--loss`` random drop each way on every robot's link, the same seeds, real
  time at ``--time-scale``: mean cost, trials completed, per-robot fraction of sensing cycles received (the
  LD nodes' RobotStatus counts), and ``cost_ratio`` lossy / loss-free;
- ``link_cut``: robot 0's link cut mid-trial: wall s until the simulator's applied wheels of robot 0 are
  zero (``stop_s``), and after the link comes back until they are not (``rejoin_s``);
- ``discovery``: the discovery server killed mid-trial (does the trial complete?), restarted, then a new LD
  node for the last robot started mid-trial: wall s until the simulator moves that robot (``join_s``);
- ``time_scale``: loss-free mean cost at time scale 1 on the first ``--scale-trials`` seeds, against the
  same seeds at ``--time-scale``.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from typing import Any

from flock_bringup.discovery import SERVER_LEASE_S, SERVER_RESTART_DELAY_S, WRITER_HEARTBEAT_S
from flock_bringup.graph_config import GraphConfig
from flock_testbeds.lan.control import DriverError, DriverProcess, sensing_fractions
from flock_testbeds.lan.graph import SERVER, LanGraph, LanNet, lan_graph
from flock_testbeds.lan.netns import Lan, robot_host, unavailable


def progress(text: str) -> None:
    """Print one progress line to stderr."""
    print(f"[bench lan] {text}", file=sys.stderr, flush=True)


def run_condition(driver: DriverProcess, label: str, seeds: list[int], theta: float, robots: int) -> dict[str, Any]:
    """Run one trial per seed and summarise: mean cost, completed trials, per-robot sensing fractions."""
    costs: list[float] = []
    fractions: list[list[float]] = [[] for _ in range(robots)]
    completed = 0
    started = time.monotonic()
    for seed in seeds:
        trial = driver.trial(seed, theta)
        costs.append(trial["C"])
        completed += bool(trial["completed"])
        for k, value in enumerate(sensing_fractions(trial, robots)):
            if value is not None:
                fractions[k].append(value)
        progress(f"{label}: seed {seed} C={trial['C']:.3f} T={trial['T']:.1f} s wall {trial['wall_s']:.1f} s")
    received = [round(statistics.fmean(f), 4) if f else None for f in fractions]
    known = [f for f in received if f is not None]
    return {"mean_cost": statistics.fmean(costs), "costs": costs, "trials": len(seeds), "completed": completed,
            "sensing_received": received, "sensing_received_min": min(known) if known else None,
            "wall_s": round(time.monotonic() - started, 1)}


def link_cut(driver: DriverProcess, lan: Lan, seed: int, robot: int = 0, outage: float = 1.5) -> dict[str, Any]:
    """Cut ``robot``'s link one wall second into a trial for ``outage`` s; time the stop and the rejoin."""
    host = robot_host(robot)
    driver.send(op="trial", seed=seed, theta=0.0, watch=robot)
    start = driver.wait("trial_start", 30.0)
    driver.wait("wheels", 30.0, lambda e: e["moving"])
    time.sleep(max(0.0, start["t"] + 1.0 - time.monotonic()))
    cut_at = time.monotonic()
    lan.cut(host)
    try:
        stopped = driver.wait("wheels", 10.0, lambda e: not e["moving"] and e["t"] >= cut_at)
        time.sleep(max(0.0, cut_at + outage - time.monotonic()))
    finally:
        restored_at = time.monotonic()
        lan.restore(host)
    moving = driver.wait("wheels", 30.0, lambda e: e["moving"] and e["t"] >= restored_at)
    trial = driver.wait("trial", 600.0)
    status = trial["status"].get(str(robot))
    return {"robot": robot, "outage_s": outage, "stop_s": round(stopped["t"] - cut_at, 3),
            "rejoin_s": round(moving["t"] - restored_at, 3), "trial_completed": trial["completed"],
            "stale_stops": status[2] if status else None}


def discovery_loss(driver: DriverProcess, graph: LanGraph, seeds: tuple[int, int]) -> dict[str, Any]:
    """Kill the discovery server mid-trial, restart it, then replace the last robot's LD node by a new one.

    ``join_s``: wall s from starting the new node (a trial is requested at once; the trial manager waits for
    every robot's LD node) until the simulator moves that robot. The old node leaves once the server is back:
    a participant that leaves while the server is down is never reported gone to the others.
    """
    new = graph.config.robots - 1
    driver.send(op="trial", seed=seeds[0], theta=0.0)
    start = driver.wait("trial_start", 30.0)
    time.sleep(max(0.0, start["t"] + 1.0 - time.monotonic()))
    graph.kill(SERVER)
    killed_at = time.monotonic()
    first = driver.wait("trial", 600.0)
    progress(f"discovery server killed mid-trial: trial completed={first['completed']}")
    time.sleep(max(0.0, killed_at + SERVER_RESTART_DELAY_S - time.monotonic()))  # clients drop it
    out: dict[str, Any] = {"trial_completed_without_server": first["completed"], "new_robot": new,
                           "server_down_s": round(time.monotonic() - killed_at, 1),
                           "server_lease_s": SERVER_LEASE_S}
    graph.start_server()
    time.sleep(SERVER_LEASE_S + 1.0)  # the clients announce themselves to the new server
    graph.stop_one(f"ld_node_{new}")
    time.sleep(1.0)
    started_at = time.monotonic()
    graph.start_robot(new)
    driver.send(op="trial", seed=seeds[1], theta=0.0, watch=new)
    try:
        moving = driver.wait("wheels", 60.0, lambda e: e["moving"] and e["t"] >= started_at)
        out["join_s"] = round(moving["t"] - started_at, 3)
        out["second_trial_completed"] = driver.wait("trial", 600.0)["completed"]
    except DriverError as error:
        out.update(join_s=None, error=str(error))
    return out


def _graph_run(lan: Lan, config: GraphConfig, net: LanNet, work: Any) -> Any:
    """Start the graph on ``lan``, wait for it, run ``work(driver, graph)``, stop it."""
    with LanGraph(lan, config, net) as graph, DriverProcess(graph) as driver:
        try:
            driver.ready(timeout=120.0)
            return work(driver, graph)
        except Exception:
            for name in graph.exited():
                progress(f"process {name} exited; its log ends:\n{graph.tail(name)}")
            raise


def bench_lan(args: argparse.Namespace) -> dict[str, Any]:
    """Run every part of ``flock bench lan`` and return the figures."""
    why = unavailable()
    if why:
        raise RuntimeError(f"flock bench lan cannot build a LAN here: {why}")
    if args.robots < 2 or args.trials < 1 or not 0.0 <= args.loss < 1.0:
        raise ValueError("need --robots >= 2, --trials >= 1 and 0 <= --loss < 1")
    seeds = [args.seed + k for k in range(args.trials)]
    config = lan_graph(robots=args.robots, world=args.world, time_scale=args.time_scale)
    net = LanNet(writer_heartbeat=args.heartbeat)
    out: dict[str, Any] = {"robots": args.robots, "world": args.world, "time_scale": args.time_scale,
                           "writer_heartbeat_s": args.heartbeat,
                           "loss_each_way": args.loss, "theta": args.theta, "seeds": seeds}
    with Lan(robots=args.robots) as lan:
        progress(f"LAN {lan.name} on {lan.subnet}: workstation {lan.ip('ws')}, {args.robots} robots")

        def main_part(driver: DriverProcess, graph: LanGraph) -> None:
            out["ld_command"] = "flock robot"
            free = run_condition(driver, "loss-free", seeds, args.theta, args.robots)
            for k in range(args.robots):
                lan.set_loss(robot_host(k), args.loss)
            lossy = run_condition(driver, f"loss {args.loss:.0%}", seeds, args.theta, args.robots)
            for k in range(args.robots):
                lan.set_loss(robot_host(k), 0.0)
            out["conditions"] = {"loss_free": free, "lossy": lossy}
            out["cost_ratio"] = lossy["mean_cost"] / free["mean_cost"]
            out["link_cut"] = link_cut(driver, lan, args.seed + 500)
            progress(f"link cut: {out['link_cut']}")
            out["discovery"] = discovery_loss(driver, graph, (args.seed + 600, args.seed + 601))
            progress(f"discovery server: {out['discovery']}")

        _graph_run(lan, config, net, main_part)
        scale_seeds = seeds[:args.scale_trials]
        if scale_seeds:
            config.time_scale = 1.0
            slow = _graph_run(lan, config, net, lambda d, g: run_condition(d, "time scale 1", scale_seeds,
                                                                           args.theta, args.robots))
            fast = [c for s, c in zip(seeds, out["conditions"]["loss_free"]["costs"]) if s in scale_seeds]
            out["time_scale_check"] = {"seeds": scale_seeds, "mean_cost_scale_1": slow["mean_cost"],
                                       f"mean_cost_scale_{args.time_scale:g}": statistics.fmean(fast),
                                       "costs_scale_1": slow["costs"], "wall_s_scale_1": slow["wall_s"],
                                       "sensing_received_min_scale_1": slow["sensing_received_min"]}
        out["leaked_packets"] = lan.leaks()
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``flock bench lan``."""
    parser.add_argument("--robots", type=int, default=10, help="robots, one LD node and namespace each")
    parser.add_argument("--trials", type=int, default=20, help="trials per loss condition (same seeds)")
    parser.add_argument("--loss", type=float, default=0.10, help="drop probability each way on every robot link")
    parser.add_argument("--time-scale", type=float, default=2.0,
                        help="simulated seconds per wall second (5 saturates 2 cores with 10 robots)")
    parser.add_argument("--world", default="obs1")
    parser.add_argument("--theta", type=float, default=0.0, help="failure probability of the trials")
    parser.add_argument("--seed", type=int, default=1, help="first seed")
    parser.add_argument("--heartbeat", type=float, default=WRITER_HEARTBEAT_S,
                        help="reliable writers' heartbeat period, s (0 = Fast DDS's default, 3 s)")
    parser.add_argument("--scale-trials", type=int, default=3,
                        help="seeds rerun loss-free at time scale 1 (0 = skip that check)")
