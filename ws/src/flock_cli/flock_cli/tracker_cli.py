"""``flock tracker``: the running overhead tracker from the command line (``overhead_tracker.client``).

- ``flock tracker reset``   initialise the tracks from the newest frame; print the numbering, or why not (status 1).
- ``flock tracker status``  print the tracker's diagnostics and every track's state.
- ``flock tracker params``  print every tracker parameter at its default with its description (a settings
  file for ``flock lab --tracker-config``); ``--check FILE`` checks such a file.
"""
from __future__ import annotations

import argparse
import sys

from flock_cli.options import FORMATTER


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``tracker`` sub-command and its actions."""
    tracker = sub.add_parser("tracker", help="the running overhead tracker: initialise its tracks, show its status, "
                             "list its parameters", formatter_class=FORMATTER,
                             description="Talk to the overhead tracker running on this ROS_DOMAIN_ID.")
    actions = tracker.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    reset = actions.add_parser("reset", help="initialise the tracks from the newest frame's detections",
                               description="Call the tracker's ~/reset and print the outcome: each robot's pose "
                               "and number, or why the tracks could not be initialised (exit status 1).",
                               formatter_class=FORMATTER)
    status = actions.add_parser("status", help="print the tracker's diagnostics and tracks", formatter_class=FORMATTER)
    for parser in (reset, status):
        parser.add_argument("--timeout", type=float, default=10.0, help="s to wait for the tracker")
    reset.set_defaults(func=cmd_reset)
    status.set_defaults(func=cmd_status)
    params = actions.add_parser("params", help="print every tracker parameter (a settings file) or check one",
                                formatter_class=FORMATTER)
    params.add_argument("--check", metavar="FILE.yaml", help="check a tracker settings file and print what it sets")
    params.set_defaults(func=cmd_params)


def _timeout(args: argparse.Namespace) -> float:
    if not 0.1 <= args.timeout <= 600.0:
        raise ValueError(f"--timeout must be in [0.1, 600] s, got {args.timeout}")
    return float(args.timeout)


def cmd_reset(args: argparse.Namespace) -> int:
    """Run ``flock tracker reset``: 0 when the tracks were initialised, 1 when not."""
    from overhead_tracker.client import TrackerClient

    with TrackerClient(_timeout(args)) as client:
        try:
            ok, report = client.reset()
        except TimeoutError as error:
            print(f"flock tracker reset: error: {error}", file=sys.stderr)
            return 1
    print(report if ok else f"flock tracker reset: {report}", file=sys.stdout if ok else sys.stderr)
    return 0 if ok else 1


def cmd_status(args: argparse.Namespace) -> int:
    """Run ``flock tracker status``: 0 when the tracker answered (whatever its level), 1 when it did not."""
    from overhead_tracker.client import TrackerClient

    with TrackerClient(_timeout(args)) as client:
        try:
            status = client.status()
        except TimeoutError as error:
            print(f"flock tracker status: error: {error}", file=sys.stderr)
            return 1
    print(status.describe())
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    """Run ``flock tracker params``: the full settings file, or the checked contents of ``--check``."""
    from overhead_tracker.settings import load_settings, settings_yaml

    if args.check:
        for name, value in load_settings(args.check).items():
            print(f"{name}: {value!r}")
        return 0
    sys.stdout.write(settings_yaml())
    return 0
