"""The paper bench (``flock bench engine``), one optimisation run (``optimize``), a graph trial (``ros``)."""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import tempfile
import time
from typing import Any

from flock_bringup.graph_options import check_world, graph_config
from flocking_core.ld.params import LDParams
from flocking_core.trial.task import F_DEFAULT_THETA
from flocking_core.world.layout import load_world


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far (MiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def bench_engine(world: str = "obs2", batch: int = 1000, theta: float = F_DEFAULT_THETA, repeats: int = 3,
                 threads: int | None = None, seed: int = 0, engine_kind: str = "exact") -> dict[str, Any]:
    """Time the batch engine on ``batch`` trials with default parameters; medians over ``repeats``.

    ``engine_kind`` "exact" (the default engine) or "lanes" (``BatchEngine(exact=False)``). Also
    reports robot-steps per second of process CPU time (``cpu_robot_steps_per_s``: all threads).
    """
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec

    engine = BatchEngine(world, threads=threads, exact=engine_kind == "exact")
    engine.run([TrialSpec(seed=seed, timeout=1.0)])  # compile (or load the cache) outside the timing
    specs = [TrialSpec(params=LDParams.default(), theta=theta, seed=seed + k) for k in range(batch)]
    rates, cpu_rates, trial_rates, walls = [], [], [], []
    for _ in range(repeats):
        start, cpu_start = time.perf_counter(), time.process_time()
        results = engine.run(specs)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
        robot_steps = sum(int(round(r.T / engine.dt)) for r in results) * engine.world.robots
        rates.append(robot_steps / wall)
        cpu_rates.append(robot_steps / cpu)
        trial_rates.append(batch / wall)
        walls.append(wall)
        print(f"  {batch} trials in {wall:.2f} s: {robot_steps / wall / 1e6:.2f} M robot-steps/s "
              f"({robot_steps / cpu / 1e6:.2f} M per CPU second)", flush=True)
    import numba

    return {
        "robot_steps_per_s": statistics.median(rates), "cpu_robot_steps_per_s": statistics.median(cpu_rates),
        "engine": engine_kind, "trials_per_s": statistics.median(trial_rates),
        "wall_s_median": statistics.median(walls), "peak_rss_mb": peak_rss_mb(), "batch": batch,
        "robots": engine.world.robots, "world": engine.world.name, "theta": theta, "repeats": repeats,
        "threads": threads or numba.get_num_threads(),
        "mean_trial_s": statistics.fmean(r.T for r in results),
    }


ROBOT_STEP_S = 0.1  # s: the batch engine's default step (BatchEngine dt), as flock optimize runs it


def _stored_sim_seconds(db: str) -> tuple[float, int]:
    """Return the summed simulated time (s) and the number of the trials stored in ``db``."""
    import sqlite3

    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as con:
        total, count = con.execute("SELECT COALESCE(SUM(T), 0), COUNT(*) FROM trials").fetchone()
    return float(total), int(count)


def bench_optimize(experiment: str = "paper", condition: str | None = None, workers: int = 1,
                   lookahead: int | None = None, engine_kind: str = "exact") -> dict[str, Any]:
    """Time one full optimisation run (run 0 of one condition, all cycles) on the batch engine.

    ``engine_kind`` "lanes" evaluates on the lane engine (the same results in distribution, not bit for bit).

    Returns ``run_wall_s`` (s, store writes included, the engine's JIT warm-up excluded),
    ``trials_per_s`` (all trials of the run, evaluations included), ``robot_steps_per_s`` (the stored trials'
    simulated time in 0.1 s robot-steps per wall second: comparable with ``flock bench engine``, whose trials all
    use the default parameters), ``mean_trial_s`` (simulated s), trial counts and final cost.
    """
    from flocking_core.optimize.backends import engine_evaluate, lane_engine_evaluate
    from flocking_core.optimize.experiment_file import load_experiment
    from flocking_core.optimize.optimizer import RacingRun
    from flocking_core.optimize.placement import make_backend
    from flocking_core.optimize.runner import run_experiment
    from flocking_core.trial.spec import TrialSpec

    exp = load_experiment(experiment)
    cond = exp.condition(condition) if condition else exp.conditions[0]
    evaluate = {"exact": engine_evaluate, "lanes": lane_engine_evaluate}[engine_kind]
    # warm-up: compile / load the engine before timing
    evaluate(cond.world, [TrialSpec(params=LDParams.default(), seed=0, timeout=1.0, controller=cond.controller)])
    with tempfile.TemporaryDirectory() as tmp:
        backend = make_backend(evaluate, workers=workers)
        t0 = time.perf_counter()
        try:
            runner = run_experiment(exp, os.path.join(tmp, "bench.sqlite"), backend, [cond.name], 1, None,
                                    lookahead=lookahead)
        finally:
            backend.close()
        wall = time.perf_counter() - t0
        sim_s, stored = _stored_sim_seconds(os.path.join(tmp, "bench.sqlite"))
    job = runner.jobs[(cond.name, 0, "race")]
    assert isinstance(job, RacingRun)  # the "race" job of a condition is the paper's optimiser
    total = job.trials_told + job.eval_trials_used
    last = job.evals.get(exp.cycles)
    return {
        "experiment": exp.name, "condition": cond.name, "cycles": exp.cycles, "engine": engine_kind,
        "workers": workers,
        "run_wall_s": round(wall, 3), "trials_per_s": round(total / wall, 1), "trials": total,
        "robot_steps_per_s": round(sim_s / ROBOT_STEP_S * load_world(cond.world).robots / wall),
        "mean_trial_s": round(sim_s / max(1, stored), 2),
        "race_trials": job.trials_used, "race_trials_evaluated": job.trials_told, "lookahead": runner.lookahead,
        "eval_trials": job.eval_trials_used, "final_cost": None if last is None else last["stats"]["mean_C"],
        "cap_hits": sum(1 for r in job.races if r["cap_hit"]),
    }


def warm_up(client: Any, world: str, seed: int, attempts: int = 3) -> None:
    """Run a 5 s warm-up trial, again when its goal goes unanswered.

    With a few dozen participants the graph can look ready (every endpoint matched from the client's side) while
    the action's reply path is still being discovered: Fast DDS then drops the goal's response ("failed to send
    response (timeout)"), which the client sees as a timeout, or the next goal is refused while the first runs.
    """
    from trial_manager.client import TrialRejected

    for attempt in range(attempts):
        try:
            client.run_trial(world=world, theta=0.0, seed=seed, timeout=5.0)
            return
        except (TimeoutError, TrialRejected):
            if attempt == attempts - 1:
                raise
            time.sleep(5.0)


def bench_ros(args: argparse.Namespace) -> dict[str, Any]:
    """One trial through a fresh graph in lockstep: simulated seconds per wall second, command latency."""
    from flock_bringup.graph import Graph
    from trial_manager.client import TrialClient

    if not args.world:
        args.world = "obs1" if args.robots <= 10 else "open100"
    check_world(args.world)
    args.mode = "lockstep"
    started = time.monotonic()
    graph = Graph(graph_config(args, args.world)).start()
    try:
        with TrialClient(timeout=30.0) as client:
            client.wait_ready(timeout=600.0)
            ready_s = time.monotonic() - started  # every process started and every endpoint matched
            participants = len(graph.processes) + 1  # one DDS participant per process, this client's included
            warm_up(client, args.world, args.seed + 1000)
            client.sim_stats()
            outcome = client.run_trial(world=args.world, theta=args.theta, seed=args.seed, timeout=args.timeout)
            stats = client.sim_stats() or {}
    finally:
        graph.stop()
    return {"realtime_factor": outcome.T / outcome.wall_s, "cmd_latency_ms_p50": stats.get("cmd_latency_ms_p50"),
            "cmd_latency_ms_p99": stats.get("cmd_latency_ms_p99"), "sim_s": outcome.T, "wall_s": outcome.wall_s,
            "cycles": stats.get("cycles"), "go_wait_ms_mean": stats.get("go_wait_ms_mean"),
            "cmd_phase_ms_mean": stats.get("cmd_phase_ms_mean"), "watchdog_stops": stats.get("watchdog_stops"),
            "world": args.world, "robots": len(outcome.robots), "backend": args.backend, "executor": args.executor,
            "ld_processes": args.ld_processes, "participants": participants, "ready_s": ready_s,
            "compose": args.compose, "cost": outcome.C,
            "completed": outcome.completed, "cpus": len(os.sched_getaffinity(0))}
