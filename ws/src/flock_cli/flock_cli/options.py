"""Argument helpers shared by the ``flock`` commands: trial options and LD parameters.

The graph options (``add_graph_options``, ``graph_config``) belong to the bring-up: ``flock_bringup.graph_options``.

Only light imports here (argparse, the LD parameter table, the world list): ``flock --help`` builds
every parser, so anything heavy is imported inside the command that needs it.
"""
from __future__ import annotations

import argparse
from typing import Sequence

from flock_cli import formatter
from flocking_core.ld.params import PARAM_NAMES, LDParams, ParameterError, load_params_yaml
from flocking_core.trial.task import F_DEFAULT_THETA
from flocking_core.world.layout import list_worlds

FORMATTER = formatter.FORMATTER
PARAMS_HELP = f"LD parameters (a YAML mapping of {', '.join(PARAM_NAMES)})"


def add_ld_options(parser: argparse.ArgumentParser, params_help: str = PARAMS_HELP,
                   set_help: str = "override single LD parameters") -> None:
    """Add ``--params FILE.yaml`` and ``--set NAME=VALUE ...`` (read them with ``load_trial_params``)."""
    parser.add_argument("--params", metavar="FILE.yaml", help=params_help)
    parser.add_argument("--set", nargs="+", default=[], metavar="NAME=VALUE", help=set_help)


def add_trial_options(parser: argparse.ArgumentParser) -> None:
    """Add the options of a batch-engine trial: world, failure rate, seed, LD parameters, controller, noise."""
    parser.add_argument("--world", default="obs2", metavar="NAME|PATH",
                        help=f"world name ({', '.join(list_worlds())}) or a world YAML file")
    parser.add_argument("--theta", type=float, default=F_DEFAULT_THETA,
                        help="failure probability per robot per 1 s period, in [0, 1]; 0 = no failures")
    parser.add_argument("--seed", type=int, default=1, help="seed of the first trial; trial k uses seed+k")
    parser.add_argument("--timeout", type=float, default=600.0, help="simulated seconds before a trial times out")
    add_ld_options(parser, PARAMS_HELP + "; missing ones keep their defaults",
                   "override single LD parameters, e.g. --set N=0 P=2")
    parser.add_argument("--controller", default="ld", choices=("ld", "centring", "boids"),
                        help="controller: LD, flock centring only (LD without dCoM), or boids with explicit headings")
    parser.add_argument("--range-noise", type=float, default=0.0, help="std of Gaussian range noise (m)")
    parser.add_argument("--bearing-noise", type=float, default=0.0, help="std of Gaussian bearing noise (rad)")


def load_ld_params(path: str | None, overrides: Sequence[str] = ()) -> LDParams:
    """Read LD parameters from a YAML file (defaults without one), then apply ``NAME=VALUE`` overrides."""
    params = load_params_yaml(path) if path else LDParams.default()
    values: dict[str, float] = {}
    for item in overrides:
        name, sep, value = item.partition("=")
        if not sep:
            raise ParameterError(f"--set expects NAME=VALUE, got '{item}'")
        try:
            values[name] = float(value)
        except ValueError:
            raise ParameterError(f"--set {name}: '{value}' is not a number") from None
    unknown = sorted(set(values) - set(PARAM_NAMES))
    if unknown:
        raise ParameterError(f"unknown LD parameter(s) {', '.join(unknown)} (known: {', '.join(PARAM_NAMES)})")
    return params.replace(**values) if values else params


def load_trial_params(args: argparse.Namespace) -> LDParams:
    """Return the LD parameters named by ``--params`` and ``--set``."""
    return load_ld_params(args.params, args.set)
