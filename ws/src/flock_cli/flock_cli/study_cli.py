"""``flock study NAME``: every study's front door (the findings of the paper, fidelity, the graph at scale).

``findings`` is parsed here; every other study keeps its options in its own module (``flock_studies.NAME``),
the way ros2cli's verbs do, and gets the rest of the command line: ``flock study fidelity --help``.
"""
from __future__ import annotations

import argparse
import importlib
from typing import Any

from flock_cli.options import FORMATTER

# study name -> (module of flock_studies with main(argv), summary)
STUDIES: dict[str, tuple[str, str]] = {
    "fidelity": ("fidelity", "batch engine against pybullet: cost distributions and trajectories (docs/FIDELITY.md)"),
    "lab-fidelity": ("lab_fidelity", "the ROS lab (tracker sensing) against the batch engine (docs/FIDELITY.md)"),
    "graph-scale": ("graph_scale", "the ROS graph at scale: robots over LD processes (docs/ros_graph.md)"),
    "findings-profiles": ("findings_profiles", "cost profiles of the modelling variants (rows for findings)"),
    "findings-races": ("findings_races", "the eta-rule readings at the race level (rows for findings)"),
    "findings-replay": ("findings_replay", "replay a stored run's final sets on fresh seeds"),
    "findings-trap": ("findings_trap", "the cost landscape at the trapped Obs2F set (for findings)"),
    "findings-verify": ("findings_verify", "re-simulate a sample of a store's trials: same bits as stored?"),
}


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``study`` sub-command (``flock study findings ...``)."""
    parser = sub.add_parser("study", help="studies of stored results (findings of the paper)",
                            description="Studies of stored optimisation results.", formatter_class=FORMATTER)
    studies = parser.add_subparsers(dest="study", metavar="STUDY")
    studies.required = True
    p = studies.add_parser(
        "findings", formatter_class=FORMATTER,
        help="test the paper's Section IV-A findings (ANOVA, CI, TOST), the trap, the timeout costs, the variants",
        description="Test each finding of the paper's Section IV-A on a results store of the paper experiment "
        "for each --runs count (pointwise one-way ANOVA p < .01 with > 1 significant point, 95 %% CIs, TOST), "
        "compare the trap-escape race with the paper's method on the same seeds, and summarise the modelling "
        "variants' cost profiles (flock study findings-profiles). See docs/FINDINGS.md.")
    p.add_argument("--db", help="results store of the paper experiment (e.g. 30 runs)")
    p.add_argument("--experiment", default="findings30", help="experiment name in --db")
    p.add_argument("--runs", type=int, nargs="+", default=[10, 30], metavar="N", help="runs per condition to test")
    p.add_argument("--escape-db", help="results store of the trap-escape experiment (same seeds)")
    p.add_argument("--escape-experiment", default="escape30")
    p.add_argument("--profiles", nargs="+", help="JSON-lines rows of findings_profiles (one table per file)")
    p.add_argument("--races", help="JSON rows of findings_races (the eta-rule readings at the race level)")
    p.add_argument("--variant", nargs=2, metavar=("DB", "EXPERIMENT"), action="append",
                   help="a variant experiment's store (e.g. eta_rule: intent) whose Obs2 findings are tested too "
                   "(repeatable)")
    p.add_argument("--trap", help="JSON of flock study findings-trap (the cost landscape at the trapped set)")
    p.add_argument("--trap-db", help="a paper-method store holding the trapped Obs2F run (its first race)")
    p.add_argument("--trap-run", type=int, default=0, help="the trapped run in --trap-db")
    p.add_argument("--timeout-db", nargs=2, metavar=("DB", "EXPERIMENT"),
                   help="store of the task.timeout_cost distance_to_goal experiment: compared with the paper's cost "
                   "(--db, --escape-db, or --earlier)")
    p.add_argument("--retest", nargs=2, metavar=("DB", "EXPERIMENT"),
                   help="a store of all four conditions optimised so that no run is trapped (e.g. task.timeout_cost "
                   "distance_to_goal): every finding re-tested on it, for each --runs count it holds")
    p.add_argument("--earlier", help="an earlier findings.json: the paper method's and the escape race's per-run "
                   "Obs2F rows where their stores are not at hand")
    p.add_argument("--report", default="findings", help="output name: OUT/REPORT.md and OUT/REPORT.json")
    p.add_argument("--out", default="docs/findings", help="output folder")
    p.set_defaults(func=cmd_findings)
    for name, (module, summary) in STUDIES.items():
        study = studies.add_parser(name, help=summary, add_help=False)  # its own parser lists its options
        study.set_defaults(func=cmd_study, study_module=module, pass_rest=True)


def cmd_findings(args: argparse.Namespace) -> int:
    """Run ``flock study findings``."""
    from flock_studies.findings_study import write_findings

    return write_findings(args)


def cmd_study(args: argparse.Namespace) -> int:
    """Run ``flock study NAME ARGS...``: the study module's ``main`` with the rest of the command line."""
    module: Any = importlib.import_module(f"flock_studies.{args.study_module}")
    return int(module.main(args.rest) or 0)
