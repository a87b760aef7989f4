"""``flock optimize`` and ``flock report``: argparse sub-commands.

``register(subparsers)`` adds both sub-commands to the ``flock`` parser; each sets
``args.func`` to a handler returning an exit status (``sys.exit(args.func(args))``). User errors
(bad experiment file, bad option, incompatible, damaged or busy results database) print one line
on stderr and return status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import sys
from pathlib import Path
from typing import Callable, Sequence

__all__ = ["register", "main", "cmd_optimize", "cmd_report"]


def _user_errors() -> tuple[type[Exception], ...]:
    """Return the optimiser's user errors (imported only when a command runs)."""
    from flocking_core.optimize.backends import BackendError
    from flocking_core.optimize.experiment import ExperimentError
    from flocking_core.optimize.store import StoreError

    return (ExperimentError, StoreError, BackendError)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``optimize`` and ``report`` sub-commands to a ``flock`` sub-parser set."""
    _register_optimize(subparsers)
    _register_report(subparsers)


def _register_optimize(subparsers: argparse._SubParsersAction) -> None:
    """Add ``flock optimize``."""
    p = subparsers.add_parser(
        "optimize",
        help="run (or resume) an off-line optimisation experiment",
        description=(
            "Run the paper's off-line optimiser (8 sequential 1-D races per cycle, Tukey HSD "
            "elimination, a 30-trial evaluation after each cycle) for every condition and run of an "
            "experiment, on the batch engine. Every finished trial is stored in an SQLite database; "
            "running the same command again resumes a killed experiment without repeating a trial. One run "
            "per database at a time: a second is refused at once (RESULTS_DB.lock holds the writer's pid)."
        ),
    )
    p.add_argument("--experiment", default="paper", metavar="NAME|PATH",
                   help="a shipped experiment (paper, smoke, beyond) or a path to an experiment YAML "
                        "(default: paper)")
    p.add_argument("--db", default=None, metavar="PATH",
                   help="results database (default: results/<experiment name>.sqlite)")
    p.add_argument("--workers", type=int, default=1, metavar="K",
                   help="local worker processes; 1 (default) = in this process, the engine being "
                        "multi-threaded")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run trials on Ray: a cluster address, 'auto' (join a running cluster or start a "
                        "local one) or 'local'")
    p.add_argument("--conditions", nargs="+", default=None, metavar="NAME",
                   help="only these conditions (default: all of the experiment's)")
    p.add_argument("--runs", type=int, default=None, metavar="N", help="only runs 0..N-1 (default: all)")
    p.add_argument("--chunk-size", type=int, default=None, metavar="TRIALS",
                   help="most trials per engine call (default: the experiment's runner.chunk_size)")
    p.add_argument("--lookahead", type=int, default=None, metavar="L",
                   help="race iterations asked per block after epsilon; > 1 gives bigger batches when "
                        "few runs share the engine, at the price of some wasted trials; results do not change "
                        "(default: the experiment's runner.lookahead)")
    p.add_argument("--evaluator", default=None, metavar="MODULE:FUNC",
                   help="advanced: evaluate trials with MODULE.FUNC(world_name, specs) instead of the batch "
                        "engine")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--report", default=None, metavar="DIR", help="write the report to DIR when finished")
    p.set_defaults(func=cmd_optimize)


def _register_report(subparsers: argparse._SubParsersAction) -> None:
    """Add ``flock report``."""
    r = subparsers.add_parser(
        "report",
        help="write a Markdown + PNG report from a results database",
        description=(
            "Write the optimisation report of a results database: per-cycle performance (Fig. 5), "
            "result frequency curves of all 8 parameters (Figs. 6-7), pointwise one-way ANOVA between "
            "conditions, final parameter sets, controller and baseline comparisons, trials and wall time."
        ),
    )
    r.add_argument("db", metavar="RESULTS_DB", help="results database written by 'flock optimize'")
    r.add_argument("--out", default=None, metavar="DIR",
                   help="report folder (default: <RESULTS_DB without .sqlite>-report)")
    r.add_argument("--experiment", default=None, metavar="NAME",
                   help="which experiment of the database (default: the only one)")
    r.set_defaults(func=cmd_report)


def cmd_optimize(args: argparse.Namespace) -> int:
    """Run ``flock optimize``: user errors print one line and return 2."""
    return _guard("optimize", _optimize, args)


def cmd_report(args: argparse.Namespace) -> int:
    """Run ``flock report``: user errors print one line and return 2."""
    return _guard("report", _report, args)


def _guard(name: str, fn: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """Run ``fn(args)``; a user error prints one line and returns 2, Ctrl-C returns 130."""
    try:
        return int(fn(args) or 0)
    except _user_errors() as err:
        print(f"flock {name}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"flock {name}: interrupted (finished trials are stored; the same command resumes)", file=sys.stderr)
        return 130


def _optimize(args: argparse.Namespace) -> int:
    """Run (or resume) the experiment into its results database, then write the report if asked."""
    from flocking_core.optimize.backends import load_evaluator
    from flocking_core.optimize.experiment import select
    from flocking_core.optimize.experiment_file import load_experiment
    from flocking_core.optimize.placement import make_backend
    from flocking_core.optimize.progress import make_progress
    from flocking_core.optimize.runner import run_experiment
    from flocking_core.optimize.store import check_not_in_use, database_error

    exp = load_experiment(args.experiment)
    select(exp, args.conditions, args.runs)  # option errors before anything starts
    if args.chunk_size is not None and args.chunk_size < 1:
        raise _usage(f"--chunk-size must be >= 1, got {args.chunk_size}")
    if args.lookahead is not None and args.lookahead < 1:
        raise _usage(f"--lookahead must be >= 1, got {args.lookahead}")
    if args.workers < 1:
        raise _usage(f"--workers must be >= 1, got {args.workers}")
    db = args.db or os.path.join("results", f"{exp.name}.sqlite")
    evaluate = load_evaluator(args.evaluator)
    check_not_in_use(db)  # refused before workers or a Ray cluster start
    backend = make_backend(evaluate, workers=args.workers, ray_address=args.ray)
    progress = make_progress(f"flock optimize {exp.name} ({backend.describe()})", args.quiet)
    try:
        runner = run_experiment(exp, db, backend, args.conditions, args.runs, progress, args.chunk_size,
                                argv=sys.argv, lookahead=args.lookahead)
    except sqlite3.DatabaseError as err:  # damaged under a running experiment
        raise database_error(db, err) from None
    finally:
        if progress is not None:
            progress.close()
        backend.close()
    st = runner.stats
    if not args.quiet:
        print(f"{exp.name}: {st.evaluated} trials evaluated, {st.replayed} replayed from {db}, "
              f"{st.wall_s:.1f} s ({st.evaluated / max(st.wall_s, 1e-9):.0f} trials/s)")
    if args.report:
        from flocking_core.optimize.report import write_report

        path = write_report(db, args.report, experiment=exp.name)
        if not args.quiet:
            print(f"report: {path}")
    return 0


def _report(args: argparse.Namespace) -> int:
    """Write the report of a results database."""
    from flocking_core.optimize.report import write_report
    from flocking_core.optimize.store import database_error

    out = args.out or (str(Path(args.db).with_suffix("")) + "-report")
    try:
        path = write_report(args.db, out, experiment=args.experiment)
    except sqlite3.DatabaseError as err:  # damaged past the pages read when it was opened
        raise database_error(args.db, err) from None
    print(f"report: {path}")
    return 0


def _usage(msg: str) -> Exception:
    """Return an option error, reported like the experiment's own errors."""
    from flocking_core.optimize.experiment import ExperimentError

    return ExperimentError(msg)


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry (``python -m flock_cli.optimize_cli``) with the two sub-commands."""
    parser = argparse.ArgumentParser(prog="flock", description="Off-line optimiser of the LD flocking parameters.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    register(sub)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
