"""``flock``: the command-line front door (simulated trials, benchmarks, optimisation, the ROS graph).

Every user mistake (bad parameter, unknown world, malformed file) is reported as one line on
stderr with exit status 2; tracebacks are for bugs only.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
from typing import Callable, Sequence

from ld_flocking.params import PARAM_NAMES, LDParams, ParameterError, load_params_yaml
from swarm_sim.world import WorldError, list_worlds

from .task import F_DEFAULT_THETA

USER_ERRORS: tuple[type[BaseException], ...] = (ParameterError, WorldError, ValueError, OSError)


def _add_trial_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", default="obs2", metavar="NAME|PATH",
                        help=f"world name ({', '.join(list_worlds())}) or a world YAML file")
    parser.add_argument("--theta", type=float, default=F_DEFAULT_THETA,
                        help="failure probability per robot per 1 s period, in [0, 1]; 0 = no failures")
    parser.add_argument("--seed", type=int, default=1, help="seed of the first trial; trial k uses seed+k")
    parser.add_argument("--timeout", type=float, default=600.0, help="simulated seconds before a trial times out")
    parser.add_argument("--params", metavar="FILE.yaml", help="LD parameters (a YAML mapping of "
                        f"{', '.join(PARAM_NAMES)}); missing ones keep their defaults")
    parser.add_argument("--set", nargs="+", default=[], metavar="NAME=VALUE",
                        help="override single LD parameters, e.g. --set N=0 P=2")
    parser.add_argument("--controller", default="ld", choices=("ld", "centring", "boids"),
                        help="controller: LD, flock centring only (LD without dCoM), or boids with explicit headings")
    parser.add_argument("--range-noise", type=float, default=0.0, help="std of Gaussian range noise (m)")
    parser.add_argument("--bearing-noise", type=float, default=0.0, help="std of Gaussian bearing noise (rad)")


def load_trial_params(args: argparse.Namespace) -> LDParams:
    """The LD parameters named by --params and --set."""
    params = load_params_yaml(args.params) if args.params else LDParams.default()
    overrides: dict[str, float] = {}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep:
            raise ParameterError(f"--set expects NAME=VALUE, got '{item}'")
        try:
            overrides[name] = float(value)
        except ValueError:
            raise ParameterError(f"--set {name}: '{value}' is not a number") from None
    unknown = sorted(set(overrides) - set(PARAM_NAMES))
    if unknown:
        raise ParameterError(f"unknown LD parameter(s) {', '.join(unknown)} (known: {', '.join(PARAM_NAMES)})")
    return params.replace(**overrides) if overrides else params


def cmd_trial(args: argparse.Namespace) -> int:
    import numpy as np

    from .engine import BatchEngine, TrialSpec

    if args.trials < 1:
        raise ValueError(f"--trials must be at least 1, got {args.trials}")
    if args.plot and args.trials != 1:
        raise ValueError("--plot draws a single trial: use it with --trials 1")
    params = load_trial_params(args)
    engine = BatchEngine(args.world, threads=args.threads)
    specs = [TrialSpec(params=params, theta=args.theta, seed=args.seed + k, timeout=args.timeout,
                       record=bool(args.plot), controller=args.controller, range_noise=args.range_noise,
                       bearing_noise=args.bearing_noise) for k in range(args.trials)]
    results = engine.run(specs)
    cost = np.array([r.C for r in results])
    summary = {
        "world": engine.world.name, "trials": len(results), "theta": args.theta, "seed": args.seed,
        "controller": args.controller, "params": params.as_dict(),
        "cost_mean": float(cost.mean()), "cost_std": float(cost.std(ddof=1)) if len(cost) > 1 else 0.0,
        "completion_rate": float(np.mean([r.completed for r in results])),
        "T_mean": float(np.mean([r.T for r in results])), "D_mean": float(np.mean([r.D for r in results])),
        "I_mean": float(np.mean([r.I for r in results])),
        "failures_mean": float(np.mean([r.failures for r in results])),
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"world {summary['world']}  trials {len(results)}  theta {args.theta}  controller {args.controller}")
        print("parameters  " + "  ".join(f"{k}={v:g}" for k, v in params.as_dict().items()))
        print(f"cost C      mean {summary['cost_mean']:.3f}  std {summary['cost_std']:.3f}")
        print(f"completed   {100 * summary['completion_rate']:.1f} %")
        print(f"mean T {summary['T_mean']:.1f} s   D {summary['D_mean']:.2f} m   I {summary['I_mean']:.2f} m   "
              f"failures {summary['failures_mean']:.2f}")
    if args.plot:
        from swarm_sim.plot import plot_trial

        result = results[0]
        trajectory = result.trajectory
        title = (f"{engine.world.name}, theta={args.theta}, seed={args.seed}: "
                 f"{'completed' if result.completed else 'timed out'} at T={result.T:.1f} s\n"
                 f"D={result.D:.2f} m, I={result.I:.2f} m, C={result.C:.3f}, {result.failures} failed")
        plot_trial(engine.world, trajectory.poses, trajectory.time, trajectory.failed_at, trajectory.entered_at,
                   engine.robot.radius, title, args.plot)
        print(f"picture     {args.plot}")
    return 0


def cmd_worlds(args: argparse.Namespace) -> int:
    from swarm_sim.world import load_world

    for name in list_worlds():
        world = load_world(name)
        print(f"{name:8s} {world.robots:3d} robots, {len(world.cylinders)} cylinders, "
              f"{len(world.segments)} barrier segments: {world.description}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from . import bench

    figures = bench.run(args)
    print(json.dumps(figures))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flock", description="Leaderless distributed flocking with agent failure: simulate, benchmark, "
        "optimise, and run the ROS 2 swarm.", formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    trial = sub.add_parser("trial", help="simulate trials on the batch engine and print cost statistics",
                           description="Simulate independent trials of one world on the batch engine and print "
                           "cost statistics; with --trials 1 --plot FILE.png draw the trial.",
                           formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    _add_trial_options(trial)
    trial.add_argument("--trials", type=int, default=100, help="number of trials")
    trial.add_argument("--plot", metavar="FILE.png", help="draw the trial (needs --trials 1)")
    trial.add_argument("--threads", type=int, default=None, help="engine threads (default: all cores)")
    trial.add_argument("--json", action="store_true", help="print the statistics as one JSON object")
    trial.set_defaults(func=cmd_trial)

    worlds = sub.add_parser("worlds", help="list the shipped worlds")
    worlds.set_defaults(func=cmd_worlds)

    bench_parser = sub.add_parser("bench", help="measure speed and memory; the last line printed is JSON")
    bench_sub = bench_parser.add_subparsers(dest="bench", metavar="TARGET")
    bench_sub.required = True
    from . import bench

    bench.register(bench_sub, cmd_bench)
    try:
        from .graph_cli import register_bench as register_ros_bench
    except ImportError:
        pass
    else:
        register_ros_bench(bench_sub, cmd_bench)

    for register in _plugins():
        register(sub)
    return parser


def _plugins() -> list[Callable[[argparse._SubParsersAction], None]]:
    """Sub-command groups that live in their own modules."""
    from .optimize.cli import register as register_optimize

    registers = [register_optimize]
    for module in ("graph_cli", "protocol_cli"):
        try:
            plugin = importlib.import_module(f"{__package__}.{module}")
        except ModuleNotFoundError as error:
            if error.name != f"{__package__}.{module}":
                raise
            continue
        registers.append(plugin.register)
    return registers


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
    except KeyboardInterrupt:
        print("flock: interrupted", file=sys.stderr)
        return 130
    except USER_ERRORS as error:
        print(f"flock {args.command}: error: {error}", file=sys.stderr)
        return 2
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
