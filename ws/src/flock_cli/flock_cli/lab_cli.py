"""``flock lab``: the workstation of a lab whose LD nodes run on the robots (``flock robot --id K``).

It runs, supervised (a process that exits is restarted, ``flock_bringup.supervisor``), until Ctrl-C,
SIGTERM or SIGHUP:
  1. ``discovery_server``  a Fast DDS discovery server (``--discovery server``, the default) on
                          ``--listen``:``--port`` (UDP, 0.0.0.0:11811 by default);
  2. ``swarm_sim``         the simulator in real-time mode (``--time-scale`` simulated s per wall s), and
                          with ``--sensing tracker`` the synthetic camera and the tracker;
  3. ``trial_manager``     the trial manager.
With ``--camera-source SRC --calibration CAL.yaml`` (a real lab) there is no simulator: the tracker
reads the real camera at its own rate (a video file plays at its fps with its timestamps), every node
runs on the wall clock (nothing publishes ``/clock``) and the trial manager drives the robots to their
start poses between trials. ``--tracker-config`` sets every tracker parameter from one YAML file, and
``--marker-mode``, ``--marker-height``, ``--camera-rate``, ``--at-end`` override it. While a tracker runs,
each change of its diagnostics level is printed (a camera that stops, a video file's end).
The workstation's processes are super clients of the server (they see the whole graph: the trial
manager and ``TrialClient`` count every robot's endpoints); the robots are plain clients. ``--discovery
static --peers H1,H2`` uses unicast static peers instead (range LOCALHOST, so nothing goes out by
multicast), ``--discovery multicast`` the DDS default. ``--local-robots`` also runs the LD nodes here
(a quick check on one machine). Once the simulator and the manager answer, it prints what each robot runs.
"""
from __future__ import annotations

import argparse
import os
import socket
import sys
from typing import TYPE_CHECKING

from flock_bringup.discovery import (
    DEFAULT_PORT,
    DISCOVERY_MODES,
    WRITER_HEARTBEAT_S,
    check_discovery_range,
    client_env,
    lossy_link_env,
)
from flock_bringup.graph_options import add_graph_options, check_world, graph_config
from flock_bringup.signals import Terminated
from flock_cli.graph_cli import supervise
from flock_cli.options import FORMATTER
from flocking_ros.sensing_mode import Sensing

if TYPE_CHECKING:
    from flock_bringup.graph import Graph
    from flock_bringup.supervisor import Supervisor


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``lab`` sub-command."""
    lab = sub.add_parser("lab", help="run the workstation of a robot lab (discovery server, simulator, trial "
                         "manager); the LD nodes run on the robots", formatter_class=FORMATTER,
                         description="Start a Fast DDS discovery server, the simulator in real time and the trial "
                         "manager, supervised, and print what each robot must run; stay up until interrupted.")
    lab.add_argument("--world", default="obs1", metavar="NAME|PATH")
    lab.add_argument("--discovery", default="server", choices=DISCOVERY_MODES,
                     help="server: a Fast DDS discovery server here; static: --peers; multicast: the DDS default")
    lab.add_argument("--listen", default="0.0.0.0", metavar="IP", help="address the discovery server listens on")
    lab.add_argument("--port", type=int, default=DEFAULT_PORT, help="UDP port of the discovery server")
    lab.add_argument("--advertise", default="", metavar="HOST",
                     help="the workstation's address as the robots reach it (default: --listen, or this host's)")
    lab.add_argument("--peers", default="", metavar="H1,H2", help="static peers (the robots' addresses)")
    lab.add_argument("--time-scale", type=float, default=1.0, help="simulated seconds per wall second (0.1..20)")
    lab.add_argument("--camera-source", default="", metavar="SRC",
                     help="a real lab: the tracker reads this camera (cv2.VideoCapture device index, file or URL), or "
                     "'ros': a ROS camera driver's /camera/image_raw (see --camera-transport); no simulator, wall "
                     "clock, robots driven between trials (needs --calibration)")
    lab.add_argument("--calibration", default="", metavar="CAL.yaml", help="the camera's calibration (flock calibrate)")
    add_tracker_options(lab)
    lab.add_argument("--stall-timeout", type=float, default=5.0, metavar="S",
                     help="fail a working robot the poses show neither moving nor turning for S s (cause stalled: "
                     "its base stopped answering); 0 = never")
    lab.add_argument("--local-robots", action="store_true", help="run the LD nodes here too (a one-machine check)")
    lab.add_argument("--record-dir", default="", help="record each trial as an MCAP bag here (+ results.jsonl)")
    lab.add_argument("--log-dir", default="", help="each process's output to <name>.log here (default: inherited)")
    lab.add_argument("--writer-heartbeat", type=float, default=WRITER_HEARTBEAT_S,
                     help="reliable writers' heartbeat period, s, so that a lost command is repaired at once "
                     "(0 = Fast DDS's 3 s)")
    add_graph_options(lab)
    lab.set_defaults(func=cmd_lab, mode="realtime", watchdog=0.3)


def add_tracker_options(lab: argparse.ArgumentParser) -> None:
    """Add the tracker's options: a settings file and the camera-side flags that override it."""
    lab.add_argument("--tracker-config", default="", metavar="TRACKER.yaml",
                     help="every tracker parameter in one YAML file (`flock tracker params` writes a full one)")
    lab.add_argument("--marker-mode", choices=("position", "aruco"), default=None,
                     help="the robots' markers (default: the settings file's, else position)")
    lab.add_argument("--marker-height", type=float, default=None, metavar="M",
                     help="height of the markers above the floor, m (the robots' tops; default: the file's, else 0)")
    lab.add_argument("--camera-rate", type=float, default=None, metavar="HZ",
                     help="with --camera-source: 0 = the source's own rate (a file plays at its fps, with its "
                     "timestamps), > 0 asks the device for it or plays a file at it")
    lab.add_argument("--camera-transport", choices=("raw", "compressed"), default=None,
                     help="with --camera-source ros: the driver's /camera/image_raw (raw) or its "
                     "/camera/image_raw/compressed (JPEG or PNG)")
    lab.add_argument("--at-end", choices=("stop", "loop"), default=None,
                     help="with a video file as --camera-source: stop at its end (the default) or loop it")


def tracker_settings(args: argparse.Namespace) -> dict[str, object]:
    """Return the tracker parameters of ``--tracker-config`` overridden by the flags given (checked)."""
    from overhead_tracker.settings import ParameterTable, check_value, load_settings

    values: dict[str, object] = dict(load_settings(args.tracker_config)) if args.tracker_config else {}
    table = ParameterTable().declared
    flags = {"marker_mode": args.marker_mode, "marker_height": args.marker_height, "rate": args.camera_rate,
             "at_end": args.at_end, "transport": args.camera_transport}
    for name, value in flags.items():
        if value is not None:
            values[name] = check_value(name, value, table[name], f"--{name.replace('_', '-')}")
    return values


def lab_discovery(args: argparse.Namespace) -> tuple[str, dict[str, str], dict[str, str], str]:
    """Return (server "LISTEN:PORT" or "", the workstation's env, a robot's env, the robots' discovery option)."""
    if not 1 <= args.port <= 65535:
        raise ValueError(f"--port must be in 1..65535, got {args.port}")
    peers = [p.strip() for p in args.peers.split(",") if p.strip()]
    if args.discovery == "server":
        if peers:
            raise ValueError("--peers goes with --discovery static")
        address = f"{advertised_host(args)}:{args.port}"
        local = "127.0.0.1" if args.listen in ("0.0.0.0", "127.0.0.1") else args.listen
        return (f"{args.listen}:{args.port}", client_env(server=f"{local}:{args.port}", super_client=True),
                client_env(server=f"{local}:{args.port}"), f"--discovery-server {address}")
    if args.discovery == "static":
        if not peers:
            raise ValueError("--discovery static needs --peers H1,H2,... (the robots' addresses)")
        env = dict(client_env(peers=peers), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        return "", env, env, f"--peers {advertised_host(args)}"
    return "", {}, {}, ""


def advertised_host(args: argparse.Namespace) -> str:
    """Return the workstation's address for the robots: ``--advertise``, else ``--listen``, else this host's."""
    if args.advertise:
        return args.advertise
    if args.listen not in ("0.0.0.0", ""):
        return args.listen
    try:
        addresses = {str(info[4][0]) for info in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)}
    except OSError:
        addresses = set()
    public = sorted(a for a in addresses if not a.startswith("127."))
    return public[0] if public else "WORKSTATION_IP"


def cmd_lab(args: argparse.Namespace) -> int:
    """Run ``flock lab``: bring the workstation up, print the robots' command, supervise until interrupted."""
    from flock_bringup.graph import Graph

    check_world(args.world)
    if not 0.1 <= args.time_scale <= 20.0:
        raise ValueError(f"--time-scale must be in [0.1, 20], got {args.time_scale}")
    server, env, robot_env, robot_option = lab_discovery(args)
    heartbeat = lossy_link_env(args.writer_heartbeat)
    env, robot_env = dict(env, **heartbeat), dict(robot_env, **heartbeat)
    check_discovery_range(dict(os.environ, **env))
    os.environ.update(env)  # this process's own TrialClient is a (super) client too
    config = graph_config(args, args.world, os.path.abspath(args.record_dir) if args.record_dir else "")
    config.env, config.ld_env, config.include_ld = env, robot_env, args.local_robots
    config.discovery_server, config.log_dir = server, args.log_dir
    config.time_scale = args.time_scale
    if not 0.0 <= args.stall_timeout <= 600.0:
        raise ValueError(f"--stall-timeout must be in [0, 600] s, got {args.stall_timeout}")
    config.extra_manager = {"stall_timeout": args.stall_timeout}
    config.tracker = tracker_settings(args)
    if args.camera_source:
        if not args.calibration or not os.path.isfile(args.calibration):
            raise ValueError(f"--camera-source needs --calibration CAL.yaml (flock calibrate), got "
                             f"'{args.calibration}'")
        config.camera_source, config.calibration = args.camera_source, os.path.abspath(args.calibration)
        config.sensing, config.reposition = Sensing.TRACKER.value, "drive"
    graph = Graph(config).start()
    try:
        robots = _wait_workstation(args)
        _print_robot_commands(args, robots, robot_option, server)
        if config.sensing == Sensing.TRACKER:
            return supervise_with_tracker(graph)
        return supervise(graph, "flock lab")
    except KeyboardInterrupt as stop:
        print("flock lab: stopping", file=sys.stderr)
        if isinstance(stop, Terminated):
            raise
        return 0
    finally:
        graph.stop()


def supervise_with_tracker(graph: Graph | Supervisor, program: str = "flock lab") -> int:
    """Supervise ``graph`` and print the tracker's diagnostics level, and each change of it (e.g. a video's end)."""
    from overhead_tracker.client import TrackerClient, TrackerStatus

    last = [""]  # the first status is always printed

    def report(status: TrackerStatus) -> None:
        if status.level != last[0]:
            print(f"{program}: overhead_tracker {status.level}: {status.message}", file=sys.stderr, flush=True)
            last[0] = status.level

    with TrackerClient(on_status=report) as client:
        return supervise(graph, program, lambda seconds: client.spin_until(lambda: False, timeout=seconds))


def _wait_workstation(args: argparse.Namespace, timeout: float = 120.0) -> int:
    """Wait until the trial manager's action and the simulator answer; return the number of robots."""
    import time

    from flocking_core.world.layout import load_world
    from flocking_ros.adapter import ROBOT_POSES
    from trial_manager.client import TrialClient

    with TrialClient() as client:
        deadline = time.monotonic() + timeout
        if not client.action.wait_for_server(timeout_sec=timeout):
            raise TimeoutError("the trial manager's /run_trial action server is not available")
        while client.node.count_publishers(ROBOT_POSES) < 1:
            if time.monotonic() > deadline:
                raise TimeoutError(f"nothing publishes {ROBOT_POSES} (the simulator or the tracker)")
            client.executor.spin_once(timeout_sec=0.1)
    return args.robots or load_world(args.world).robots


def _print_robot_commands(args: argparse.Namespace, robots: int, robot_option: str, server: str) -> None:
    """Print what the lab runs and the command each robot must run."""
    where = f"discovery server {server}" if server else f"discovery {args.discovery}"
    if args.camera_source == "ros":
        from flocking_ros.camera_dds import camera_dds_env

        driver = " ".join(f"{k}={v}" for k, v in camera_dds_env().items())
        print(f"flock lab: the tracker takes a camera driver's frames; start the driver with {driver} so that its "
              "frames reach the tracker whole (docs/TRACKER.md, Frames from a camera driver)", file=sys.stderr)
    floor = f"tracker on {args.camera_source}" if args.camera_source else \
        f"simulator ({args.world}, real time x{args.time_scale:g}, sensing {args.sensing})"
    print(f"flock lab: {floor} and trial manager up; {where}; "
          f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}; Ctrl-C stops the lab", file=sys.stderr)
    if args.local_robots:
        print(f"flock lab: the {robots} LD nodes run here (--local-robots)", file=sys.stderr)
        return
    domain = os.environ.get("ROS_DOMAIN_ID")
    prefix = f"ROS_DOMAIN_ID={domain} " if domain else ""
    print(f"flock lab: on each robot K in 0..{robots - 1} run:", file=sys.stderr)
    print(f"  {prefix}flock robot --id K {robot_option}".rstrip(), file=sys.stderr, flush=True)
