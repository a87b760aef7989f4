"""``flock bench scout``: a real-time trial through the lab with emulated Scouts against the same trial on wheels.

Per run ``r`` (seed ``--seed`` + r) a fresh ``ScoutLab`` per base on one ``Lan`` (root;
``flock_testbeds.lan.scout_lab``), the bases interleaved (scout first on even runs, last on odd ones) so that the
machine's load falls on both alike: ``scout`` (robot model ``moorebot_scout``, ``flock robot --base scout`` through
each Scout's ROS 1 bridge, rosmaster and motor emulator on its own host, the emulators' motion moving the simulated
floor, the synthetic camera and tracker sensing it) and ``wheels`` (the same robot on a ``wheels`` base, ``flock
robot --base wheels``: the Scout's geometry and limits without ROS 1), and with ``--bases`` also ``twist`` (the
Scout model driven over ``cmd_vel`` directly: no bridge, no emulator). Printed (progress on stderr, the last line
one JSON object): each trial's T (s), D (m), I (m), C, the medians per base, the relative difference of each base's
median cost to ``wheels``' (and per run), the load average before and after, and the batch engine's cost of the same
seeds for each robot model (what the models alone make of it).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from typing import Any

from flock_testbeds.lan.netns import Lan
from flock_testbeds.lan.scout_lab import (
    BASE_MODELS,
    ScoutLab,
    ScoutSetup,
    run_trials,
    scout_lab_graph,
    scout_lab_unavailable,
    scout_on_wheels,
)
from flocking_ros.sensing_mode import SENSING_MODES, Sensing

FIGURES = ("T", "D", "I", "C")


def progress(text: str) -> None:
    """Print one progress line to stderr."""
    print(f"[bench scout] {text}", file=sys.stderr, flush=True)


def load() -> list[float]:
    """Return the 1, 5 and 15 minute load averages (``uptime``)."""
    return [round(v, 2) for v in os.getloadavg()]


def engine_costs(world: str, robots: int, seeds: list[int], theta: float) -> dict[str, dict[str, float]]:
    """Return the batch engine's median T, D, I, C over ``seeds`` for each robot model of the bases."""
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec
    from flocking_core.world.layout import with_robot_count

    out: dict[str, dict[str, float]] = {}
    for model in sorted(set(BASE_MODELS.values())):
        robot = scout_on_wheels() if model == "scout_on_wheels" else model
        results = BatchEngine(with_robot_count(world, robots), robot=robot).run(
            [TrialSpec(seed=s, theta=theta) for s in seeds])
        out[model] = {key: round(statistics.median(getattr(r, key) for r in results), 4) for key in FIGURES}
    return out


def summarise(trials: list[dict[str, Any]], bases: list[str]) -> dict[str, Any]:
    """Return the medians per base and each base's relative cost difference to wheels (medians, per run)."""
    medians = {}
    for base in bases:
        mine = [t for t in trials if t["base"] == base]
        medians[base] = {key: round(statistics.median(t[key] for t in mine), 4) for key in FIGURES}
        medians[base]["completed"] = sum(bool(t["completed"]) for t in mine)
    out: dict[str, Any] = {"medians": medians}
    if "wheels" in medians:
        ref = medians["wheels"]["C"]
        out["relative_to_wheels"] = {base: round(medians[base]["C"] / ref - 1.0, 4) for base in bases
                                     if base != "wheels"}
        by_seed = {t["seed"]: t["C"] for t in trials if t["base"] == "wheels"}
        out["per_run_relative_to_wheels"] = {
            base: [round(t["C"] / by_seed[t["seed"]] - 1.0, 4) for t in trials if t["base"] == base
                   and t["seed"] in by_seed] for base in bases if base != "wheels"}
    return out


def bench_scout(args: argparse.Namespace) -> dict[str, Any]:
    """Run ``flock bench scout`` and return its figures."""
    bases = [b.strip() for b in args.bases.split(",") if b.strip()]
    if not bases or any(b not in BASE_MODELS for b in bases) or len(set(bases)) != len(bases):
        raise ValueError(f"--bases: distinct names among {', '.join(BASE_MODELS)}, got '{args.bases}'")
    if args.robots < 1 or args.runs < 1 or not 0.1 <= args.time_scale <= 20.0:
        raise ValueError("need --robots >= 1, --runs >= 1 and 0.1 <= --time-scale <= 20")
    why = scout_lab_unavailable("scout" if "scout" in bases else "wheels")
    if why:
        raise RuntimeError(f"flock bench scout cannot run here: {why}")
    seeds = [args.seed + r for r in range(args.runs)]
    out: dict[str, Any] = {"robots": args.robots, "world": args.world, "time_scale": args.time_scale,
                           "scout_topic": args.scout_topic, "sensing": args.sensing,
                           "seeds": seeds, "bases": bases, "load_before": load(),
                           "cpus": len(os.sched_getaffinity(0))}
    trials: list[dict[str, Any]] = []
    started = time.monotonic()
    with Lan(robots=args.robots) as lan:
        progress(f"LAN {lan.name} on {lan.subnet}: workstation {lan.ip('ws')}, {args.robots} robot hosts")
        for run, seed in enumerate(seeds):
            for base in (bases if run % 2 == 0 else bases[::-1]):
                logs = os.path.join(args.log_dir, f"{base}_{run}") if args.log_dir else ""
                config = scout_lab_graph(base, robots=args.robots, world=args.world, time_scale=args.time_scale,
                                         sensing=args.sensing, log_dir=logs)
                lab = ScoutLab(lan, config, ScoutSetup(base, scout_topic=args.scout_topic))
                trial = run_trials(lab, [seed], args.theta, report=progress, timeout=args.timeout)[0]
                trial["load"] = load()
                trials.append(trial)
    out["wall_s"] = round(time.monotonic() - started, 1)
    out["load_after"] = load()
    out["trials"] = [{key: trial.get(key) for key in ("base", "seed", *FIGURES, "true_C", "completed", "failures",
                                                      "wall_s", "pose_source", "load", "scouts")} for trial in trials]
    out.update(summarise(trials, bases))
    out["engine"] = engine_costs(args.world, args.robots, seeds, args.theta)
    for base, figures in out["medians"].items():
        progress(f"{base}: median " + ", ".join(f"{key}={figures[key]:.3f}" for key in FIGURES))
    progress(f"relative to wheels: {out.get('relative_to_wheels')}; load {out['load_before']} -> {out['load_after']}")
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``flock bench scout``."""
    parser.add_argument("--robots", type=int, default=10, help="robots: one emulated Scout and host each")
    parser.add_argument("--world", default="obs1", metavar="NAME|PATH")
    parser.add_argument("--runs", type=int, default=3, help="runs per base (seed --seed + run, interleaved)")
    parser.add_argument("--time-scale", type=float, default=1.0, help="simulated seconds per wall second")
    parser.add_argument("--bases", default="scout,wheels",
                        help="bases compared: scout, wheels (the Scout model on a wheels base), twist (the Scout "
                        "model over cmd_vel, no bridge), moorebot (the paper's robot on wheels)")
    parser.add_argument("--scout-topic", default="cmd_vel", choices=("cmd_vel", "cmd_vel_force"),
                        help="the Scouts' topic: cmd_vel (through the ToF limiter) or cmd_vel_force (not)")
    parser.add_argument("--sensing", default=Sensing.TRACKER.value, choices=SENSING_MODES,
                        help="tracker: the lab's synthetic camera and tracker; sim: the simulator's own sensing")
    parser.add_argument("--theta", type=float, default=0.0, help="failure probability of the trials")
    parser.add_argument("--timeout", type=float, default=150.0, help="simulated s before a trial times out")
    parser.add_argument("--seed", type=int, default=1, help="first seed")
    parser.add_argument("--log-dir", default="", help="keep each lab's process logs under DIR/<base>_<run>")
