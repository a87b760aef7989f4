"""``flock tracker``: the overhead tracker from the command line (``overhead_tracker.client``).

- ``flock tracker run``     run the tracker alone on a camera (and ``--foxglove``: the live view with the
  annotated image), supervised, printing each change of its diagnostics level; no trial manager, so no
  robot gets sensing (the trial manager's go releases it).
- ``flock tracker snapshot``  save one frame of a camera (a photo of the calibration target for ``flock calibrate``).
- ``flock tracker reset``   initialise the tracks from the newest frame; print the numbering, or why not (status 1).
- ``flock tracker status``  print the tracker's diagnostics and every track's state.
- ``flock tracker params``  print every tracker parameter at its default with its description (a settings
  file for ``flock lab --tracker-config``); ``--check FILE`` checks such a file.
"""
from __future__ import annotations

import argparse
import sys

from flock_bringup.graph_options import check_world
from flock_bringup.signals import Terminated
from flock_cli.lab_cli import add_tracker_options, supervise_with_tracker, tracker_settings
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
    run = actions.add_parser("run", help="run the tracker alone on a camera (and the live view), until Ctrl-C",
                             formatter_class=FORMATTER, description="Run the tracker node on --camera-source "
                             "(and with --foxglove the live view: the annotated image in Foxglove), supervised, and "
                             "print each change of its diagnostics level. No robot gets sensing: there is no trial.")
    run.add_argument("--camera-source", required=True, metavar="SRC",
                     help="cv2.VideoCapture device index, file or URL, or 'ros': a camera driver's /camera/image_raw")
    run.add_argument("--calibration", required=True, metavar="CAL.yaml", help="the camera's calibration")
    run.add_argument("--world", default="obs1", metavar="NAME|PATH")
    run.add_argument("--robots", type=int, default=0, help="robots tracked (0 = the world's count)")
    run.add_argument("--foxglove", type=int, nargs="?", const=8765, default=-1, metavar="PORT",
                     help="also run the live view with a Foxglove WebSocket server on PORT (default 8765)")
    run.add_argument("--log-dir", default="", help="each process's output to <name>.log here (default: inherited)")
    add_tracker_options(run)
    run.set_defaults(func=cmd_run)
    snap = actions.add_parser("snapshot", help="save one frame of a camera as an image (for flock calibrate)",
                              formatter_class=FORMATTER)
    snap.add_argument("--camera-source", required=True, metavar="SRC", help="cv2.VideoCapture device, file or URL")
    snap.add_argument("--out", required=True, metavar="IMG.png", help="where to write the frame")
    snap.add_argument("--skip", type=int, default=30, help="frames read first (auto exposure settles)")
    snap.set_defaults(func=cmd_snapshot)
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


def cmd_run(args: argparse.Namespace) -> int:
    """Run ``flock tracker run``: the tracker (and the live view) until Ctrl-C; 1 if a process keeps failing."""
    import os

    from flock_bringup.graph_config import GraphConfig
    from flock_bringup.lab_graph import lab_commands
    from flock_bringup.supervisor import Supervisor
    from flocking_core.world.layout import load_world

    check_world(args.world)
    if not os.path.isfile(args.calibration):
        raise ValueError(f"--calibration: no such file '{args.calibration}' (flock calibrate writes one)")
    if args.robots < 0:
        raise ValueError(f"--robots must be non-negative, got {args.robots}")
    config = GraphConfig(robots=args.robots, world=args.world, camera_source=args.camera_source,
                         calibration=os.path.abspath(args.calibration), tracker=tracker_settings(args),
                         foxglove_port=args.foxglove, include_ld=False)
    supervisor = Supervisor()
    for name, command in lab_commands(config, args.robots or load_world(args.world).robots, {}).items():
        log = os.path.join(args.log_dir, f"{name}.log") if args.log_dir else ""
        supervisor.add(name, command, dict(os.environ), log)
    print(f"flock tracker run: tracking {args.camera_source}; ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}; "
          "`flock tracker status` and `flock tracker reset` talk to it; Ctrl-C stops it", file=sys.stderr, flush=True)
    try:
        return supervise_with_tracker(supervisor, "flock tracker run")
    except KeyboardInterrupt as stop:
        print("flock tracker run: stopping", file=sys.stderr)
        if isinstance(stop, Terminated):
            raise
        return 0
    finally:
        supervisor.stop()


def cmd_snapshot(args: argparse.Namespace) -> int:
    """Run ``flock tracker snapshot``: read ``--skip`` frames, write the next one; print its size."""
    import cv2

    if not 0 <= args.skip <= 10_000:
        raise ValueError(f"--skip must be in [0, 10000], got {args.skip}")
    source = args.camera_source
    capture = cv2.VideoCapture(int(source) if source.isdigit() else source)
    try:
        if not capture.isOpened():
            raise OSError(f"cannot open camera source '{source}'")
        image = None
        for _ in range(args.skip + 1):
            ok, frame = capture.read()
            if not ok:
                break
            image = frame
    finally:
        capture.release()
    if image is None:
        raise OSError(f"camera source '{source}' gave no frame")
    if not cv2.imwrite(args.out, image):
        raise OSError(f"cannot write '{args.out}' (a .png or .jpg path in a folder that exists)")
    print(f"wrote {args.out}: {image.shape[1]}x{image.shape[0]} px from {source}")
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
