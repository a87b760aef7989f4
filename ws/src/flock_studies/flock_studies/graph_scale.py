"""The ROS graph at scale: N robots in lockstep, their LD nodes spread over P processes (P DDS participants).

    flock study graph-scale --robots 100 --world open100 --processes 1 2 5 10 25 50 100

For each P it brings up a fresh graph (``flock bench ros``: the simulator, the trial manager and P LD-node
processes on this machine, multicast discovery on the loopback), and records how long until every endpoint is
matched, the realtime factor of a lockstep trial of ``--sim-s`` simulated seconds, and the command latency.
Rows go to ``--out`` (JSON lines, one per P; a P already there is skipped, so the study resumes).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence


def measure(robots: int, world: str, processes: int, sim_s: float, seed: int) -> dict[str, object]:
    """Run ``flock bench ros`` for one process count; return its figures."""
    from flock_bench.bench import bench_ros
    from flock_bringup.graph_options import add_graph_options

    parser = argparse.ArgumentParser()
    add_graph_options(parser)
    args = parser.parse_args(["--robots", str(robots), "--ld-processes", str(processes)])
    args.world, args.timeout, args.seed, args.theta = world, sim_s, seed, 0.0
    return bench_ros(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the study; print each row as it is measured."""
    parser = argparse.ArgumentParser(prog="flock study graph-scale", description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=100)
    parser.add_argument("--world", default="open100")
    parser.add_argument("--processes", type=int, nargs="+", default=[1, 2, 5, 10, 25, 50, 100])
    parser.add_argument("--sim-s", type=float, default=20.0, help="simulated seconds of the timed trial")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", default="docs/graph_scale.jsonl")
    args = parser.parse_args(argv)
    out = Path(args.out)
    done = set()
    if out.exists():
        done = {(row["robots"], row["ld_processes"]) for row in map(json.loads, out.read_text().splitlines())}
    for processes in args.processes:
        if (args.robots, processes) in done:
            continue
        try:
            row = measure(args.robots, args.world, processes, args.sim_s, args.seed)
        except Exception as error:  # noqa: BLE001 (the graph never answered or refused the trial: a finding too)
            row = {"robots": args.robots, "ld_processes": processes, "participants": processes + 3,
                   "error": f"{type(error).__name__}: {error}"}
        with out.open("a", encoding="utf-8") as rows:
            rows.write(json.dumps(row) + "\n")
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
