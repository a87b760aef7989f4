"""``flock``: the command-line front door (simulated trials, benchmarks, optimisation, the ROS graph).

This module only assembles the parser from the command modules (each has ``register(subparsers)``)
and runs the chosen command; run it as ``python -m flock_cli`` or the ``flock`` script. Every user
mistake (bad parameter, unknown world, malformed file) is reported as one line on stderr with exit
status 2; tracebacks are for bugs only.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from types import ModuleType
from typing import Sequence

from flock_bringup.signals import Terminated, install_termination_handlers
from flock_cli.formatter import FORMATTER

# the command modules, in the order ``flock --help`` lists them
COMMANDS = ("trial_cli", "bench_cli", "optimize_cli", "graph_cli", "lab_cli", "tracker_cli", "robot_cli", "fleet_cli",
            "containers_cli", "protocol_cli", "calibrate_cli", "markers_cli", "study_cli", "shm_cli")
# Commands parsed on their own, without importing the others (numba, the engine): ``flock fleet stop`` is an
# emergency stop and must reach the robots within half a second of the key press.
FAST = {"fleet": "fleet_cli"}


def user_errors() -> tuple[type[BaseException], ...]:
    """Return the exceptions that are a user's mistake (one line, exit status 2) rather than a bug."""
    from flocking_core.ld.params import ParameterError
    from flocking_core.optimize.store import StoreError
    from flocking_core.world.layout import WorldError

    return ParameterError, WorldError, StoreError, ValueError, OSError


def command_module(name: str) -> ModuleType:
    """Import the command module ``flock_cli.<name>``."""
    return importlib.import_module(f"flock_cli.{name}")


def build_parser(only: str = "") -> argparse.ArgumentParser:
    """Build the ``flock`` parser with every sub-command (or the module ``only``); ``args.func(args)`` runs it."""
    parser = argparse.ArgumentParser(
        prog="flock", description="Leaderless distributed flocking with agent failure: simulate, benchmark, "
        "optimise, and run the ROS 2 swarm.", formatter_class=FORMATTER)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in (only,) if only else COMMANDS:
        command_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``flock`` with ``argv`` (default: the process's); returns the exit status."""
    words = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(FAST.get(words[0], "") if words else "")
    args, rest = parser.parse_known_args(words)
    if rest and not getattr(args, "pass_rest", False):  # only ``flock study NAME`` hands the rest on
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    args.rest = rest
    from flocking_ros.security import security_refusal

    refusal = security_refusal()
    if refusal is not None:
        print(f"flock {args.command}: error: {refusal}", file=sys.stderr)
        return 2
    install_termination_handlers()
    try:
        status = args.func(args)
    except Terminated as stop:
        print(f"flock: stopped by {stop}", file=sys.stderr)
        return 128 + stop.signum
    except KeyboardInterrupt:
        print("flock: interrupted", file=sys.stderr)
        return 130
    except user_errors() as error:
        print(f"flock {args.command}: error: {error}", file=sys.stderr)
        return 2
    return int(status or 0)
