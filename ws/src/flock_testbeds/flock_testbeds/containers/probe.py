"""Probes run inside a workstation container (``docker exec``) by ``flock containers`` and its bench.

``python -m flock_testbeds.containers.probe ready --robots N [--timeout S]``: wait until the trial manager's action,
the pose source and N robots' LD nodes are all matched (``TrialClient.wait_ready``).
``python -m flock_testbeds.containers.probe trial --world W --seed S --theta P [--timeout S]``: run one trial through
the graph (default LD parameters) and report every robot's end state.
Each prints one JSON line; status 1 when the graph is not ready or the trial is refused.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Sequence


def ready(robots: int, timeout: float) -> dict[str, Any]:
    """Wait for a fully matched graph of ``robots`` robots; return the seconds it took."""
    from trial_manager.client import TrialClient

    start = time.monotonic()
    try:
        with TrialClient() as client:
            client.wait_ready(robots=robots, timeout=timeout)
            found = len(client.robots())
    except TimeoutError as error:
        return {"ready": False, "error": str(error), "wait_s": round(time.monotonic() - start, 3)}
    return {"ready": True, "robots": found, "wait_s": round(time.monotonic() - start, 3)}


def trial(world: str, seed: int, theta: float, timeout: float) -> dict[str, Any]:
    """Run one trial; return its cost, times and each robot's failure and cause."""
    from trial_manager.client import TrialClient, TrialRejected

    try:
        with TrialClient(timeout=60.0) as client:
            outcome = client.run_trial(world=world, theta=theta, seed=seed, timeout=timeout)
    except (TrialRejected, TimeoutError) as error:
        return {"ok": False, "error": str(error)}
    return {"ok": True, "C": outcome.C, "T": outcome.T, "D": outcome.D, "I": outcome.I,
            "completed": outcome.completed, "failures": outcome.failures, "wall_s": outcome.wall_s,
            "message": outcome.message,
            "robots": [{"id": k, "failed": bool(r["failed"]), "cause": r.get("failure_cause", "")}
                       for k, r in enumerate(outcome.robots)]}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the probe named by the first argument; print its JSON line."""
    parser = argparse.ArgumentParser(prog="flock-probe")
    probes = parser.add_subparsers(dest="probe", required=True)
    wait = probes.add_parser("ready")
    wait.add_argument("--robots", type=int, required=True)
    wait.add_argument("--timeout", type=float, default=60.0)
    one = probes.add_parser("trial")
    one.add_argument("--world", default="obs1")
    one.add_argument("--seed", type=int, default=1)
    one.add_argument("--theta", type=float, default=0.0)
    one.add_argument("--timeout", type=float, default=600.0)
    args = parser.parse_args(argv)
    if args.probe == "ready":
        result = ready(args.robots, args.timeout)
        print(json.dumps(result))
        return 0 if result["ready"] else 1
    result = trial(args.world, args.seed, args.theta, args.timeout)
    print(json.dumps(result))
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
