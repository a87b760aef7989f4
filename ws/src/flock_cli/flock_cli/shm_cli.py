"""``flock shm-clean``: remove the Fast DDS shared-memory files that killed processes left in /dev/shm.

The rule and its safety (a name some living process holds a lock on is never touched) are
``flocking_ros.shm``'s; every ``flock`` command that starts a graph runs the same cleaning first
(``flock_bringup.graph.Graph.start``).
"""
from __future__ import annotations

import argparse

from flock_cli.options import FORMATTER
from flocking_ros.shm import MIN_AGE_S, SHM_DIR, clean_stale_shm, clean_until_settled


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``shm-clean`` sub-command."""
    parser = sub.add_parser(
        "shm-clean", help="remove stale Fast DDS shared-memory files (left by killed processes)",
        description="Remove the Fast DDS shared-memory segments and ports (and their lock files and port "
        "semaphores) in /dev/shm that no living process holds a lock on, like Fast DDS's 'fastdds shm clean'; "
        "print each file removed and a summary. Names in use, too new to judge or being opened are left alone.",
        formatter_class=FORMATTER)
    parser.add_argument("--shm-dir", default=str(SHM_DIR), help="the shared-memory folder")
    parser.add_argument("--min-age", type=float, default=MIN_AGE_S,
                        help="s: leave lock files younger than this alone (their process may be starting)")
    parser.add_argument("--wait", action="store_true",
                        help="clean again until no name is too new to judge (at most min-age + 2 s)")
    parser.set_defaults(func=cmd_shm_clean)


def cmd_shm_clean(args: argparse.Namespace) -> int:
    """Run ``flock shm-clean``: one line per removed file, then the summary."""
    if args.min_age < 0:
        raise ValueError(f"--min-age must be >= 0, got {args.min_age}")
    if args.wait:
        report = clean_until_settled(args.shm_dir, args.min_age, timeout=args.min_age + 2.0)
    else:
        report = clean_stale_shm(args.shm_dir, args.min_age)
    for name in report.removed:
        print(f"removed {args.shm_dir.rstrip('/')}/{name}")
    print(report.summary())
    return 0
