"""``flock real-protocol``: the paper's real-robot protocol (Fig. 8) on the simulated ROS 2 graph."""
from __future__ import annotations

import argparse
import functools
import signal
import sys
import time
from types import FrameType
from typing import NoReturn

from flock_bringup.graph_options import check_world
from flock_cli.options import FORMATTER, load_ld_params
from flocking_core.trial.task import F_DEFAULT_THETA
from flocking_ros.sensing_mode import SENSING_MODES, Sensing


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``real-protocol`` sub-command."""
    parser = sub.add_parser(
        "real-protocol", help="the real-robot protocol (N = 0..9, F and NF, 210 s trials) on the ROS graph",
        description="Run the paper's real-robot protocol on the simulated ROS 2 graph: fixed LD parameters, "
        "N varied, trials per N under each failure rate, the 'real' world's 10 robots, driven through "
        "TrialClient. Results go to OUT/trials.jsonl as each trial finishes (rerun the same command to resume); "
        "then the ANOVA (p < .01) is printed and the figure written to OUT/real_protocol.png.",
        formatter_class=FORMATTER)
    parser.add_argument("--trials-per-n", type=int, default=10, help="trials per N value and condition")
    parser.add_argument("--n-values", type=int, nargs="+", default=list(range(10)), metavar="N",
                        help="N values (integers 0..9)")
    parser.add_argument("--thetas", type=float, nargs="+", default=[0.0, F_DEFAULT_THETA], metavar="THETA",
                        help="failure rates (0 = NF; F = flocking_core.trial.task.F_DEFAULT_THETA)")
    parser.add_argument("--timeout", type=float, default=210.0, help="simulated seconds per trial")
    parser.add_argument("--backend", default="pybullet", choices=("pybullet", "batch"), help="physics backend")
    parser.add_argument("--world", default="real", help="world name or YAML file")
    parser.add_argument("--seed", type=int, default=1, help="trial k of every cell uses seed SEED+k")
    parser.add_argument("--out", default="results/real_protocol", metavar="DIR", help="results folder")
    parser.add_argument("--sensing", default=Sensing.SIM.value, choices=SENSING_MODES,
                        help="sim: the simulator senses; tracker: the overhead camera and tracker in the loop")
    parser.add_argument("--params", metavar="FILE.yaml", help="fixed LD parameters (N is overridden); "
                        "default LDParams.default()")
    parser.set_defaults(func=cmd_real_protocol)


def _terminate(signum: int, frame: FrameType | None) -> NoReturn:
    """SIGTERM handler: stop like Ctrl-C, so that the graph is brought down."""
    raise KeyboardInterrupt


def cmd_real_protocol(args: argparse.Namespace) -> int:
    """Run ``flock real-protocol``: the trials not done yet, then print and draw the analysis."""
    from flock_studies import real_protocol as rp
    from trial_manager.client import TrialRejected

    params = load_ld_params(args.params)
    config = rp.ProtocolConfig(n_values=tuple(args.n_values), trials_per_n=args.trials_per_n,
                               thetas=tuple(args.thetas), timeout=args.timeout, backend=args.backend,
                               world=args.world, params=params, seed=args.seed, out=args.out,
                               sensing=args.sensing)
    config.validate()
    check_world(config.world)  # an unknown world is a one-line error before any process starts
    signal.signal(signal.SIGTERM, _terminate)
    started = time.monotonic()
    try:
        records = rp.run_protocol(config, progress=functools.partial(print, flush=True))
    except TrialRejected as error:
        print(f"flock real-protocol: error: {error}", file=sys.stderr)
        return 1
    rows, figure = rp.finish(config, records)
    trial_wall = sum(r["wall_s"] for r in records)
    print(f"done: {len(records)} trials in {config.out}/{rp.RESULTS_FILE}; this invocation "
          f"{time.monotonic() - started:.0f} s wall, {trial_wall:.0f} s of trial wall time in all")
    print(rp.summary_table(records))
    print()
    print("ANOVA (scipy.stats.f_oneway on C, significant at p < .01):")
    print(rp.format_anova(rows))
    print(f"figure {figure}")
    return 0
