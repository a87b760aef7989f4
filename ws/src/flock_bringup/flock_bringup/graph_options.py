"""The options of a ROS 2 graph brought up on this machine, and the ``GraphConfig`` they make.

``add_graph_options`` adds them to a parser (``flock up``, ``run-trial``, ``lab``, ``bench ros``, the containers'
roles); ``graph_config`` checks them and returns the graph. Light imports only: ``flock --help`` builds every parser.
"""
from __future__ import annotations

import argparse

from flock_bringup.graph_config import GraphConfig, manager_worlds
from flocking_core.physics import BACKENDS
from flocking_ros.sensing_mode import SENSING_MODES, Sensing, continuous_floor


def check_world(world: str) -> None:
    """Load the world ``world`` once, so that a bad name or file is a one-line error before anything starts."""
    from flocking_core.world.layout import load_world

    load_world(world)  # raises WorldError with the reason


def add_graph_options(parser: argparse.ArgumentParser) -> None:
    """Add the options of a ROS 2 graph brought up here (read them with ``graph_config``)."""
    parser.add_argument("--robots", type=int, default=0, help="robots in the graph (0 = the world's count)")
    parser.add_argument("--robot-model", default="moorebot", metavar="NAME|PATH",
                        help="every robot's model: a shipped name (moorebot, moorebot_twist, moorebot_scout) or a "
                        "robot YAML")
    parser.add_argument("--backend", default="batch", choices=BACKENDS, help="physics backend of the simulator")
    parser.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"),
                        help="lockstep: as fast as the controllers answer; realtime: one cycle per dt of wall time")
    parser.add_argument("--dt", type=float, default=0.1, help="sensory cycle (s)")
    parser.add_argument("--watchdog", type=float, default=2.0,
                        help="stop a robot whose command is this many wall seconds late")
    parser.add_argument("--executor", default="events", choices=("events", "single"),
                        help="executor of the LD nodes' processes: rclpy's EventsExecutor (about 1.7x the graph's "
                        "speed in lockstep, docs/ros_graph.md) or the SingleThreadedExecutor")
    parser.add_argument("--ld-processes", type=int, default=1, help="processes sharing the LD nodes")
    parser.add_argument("--compose", action="store_true", help="simulator and trial manager in one process")
    parser.add_argument("--sensing", default=Sensing.SIM.value, choices=SENSING_MODES,
                        help="who emulates the robots' sensing and the poses trials are scored from: sim (the "
                        "simulator, ground truth) or tracker (a synthetic overhead camera and the tracker)")
    parser.add_argument("--reposition", default="teleport", choices=("teleport", "drive"),
                        help="how robots get to a trial's start poses: teleport (simulator only) or drive (the trial "
                        "manager drives them on the tracked poses; needs --sensing tracker --mode realtime)")
    parser.add_argument("--foxglove", type=int, nargs="?", const=8765, default=-1, metavar="PORT",
                        help="run the live view with a Foxglove WebSocket server on PORT (default 8765; 0 = any free)")
    parser.add_argument("--worlds-dir", default="", metavar="DIR",
                        help="world files that trial goals may name (default: the folder of --world when it is a "
                        "file; otherwise shipped worlds only)")


def graph_config(args: argparse.Namespace, world: str, record_dir: str = "") -> GraphConfig:
    """Return the graph of the ``add_graph_options`` options for ``world``, recording to ``record_dir``."""
    from flocking_core.ld.robot import load_robot

    if args.robots < 0:
        raise ValueError(f"--robots must be non-negative, got {args.robots}")
    if not 0.01 <= args.dt <= 1.0:
        raise ValueError(f"--dt must be in [0.01, 1] s, got {args.dt}")
    if not 0.01 <= args.watchdog <= 600:
        raise ValueError(f"--watchdog must be in [0.01, 600] s, got {args.watchdog}")
    if not 1 <= args.ld_processes <= 256:  # one DDS participant each: see docs/ros_graph.md for the measured range
        raise ValueError(f"--ld-processes must be in [1, 256], got {args.ld_processes}")
    if args.reposition == "drive" and not continuous_floor(args.sensing, args.mode):
        raise ValueError("--reposition drive needs --sensing tracker --mode realtime: the robots are driven on the "
                         "tracked poses of a world that keeps moving between trials")
    if args.foxglove > 65535:
        raise ValueError(f"--foxglove: port must be in [0, 65535], got {args.foxglove}")
    worlds_dir = getattr(args, "worlds_dir", "")
    manager_worlds(world, worlds_dir)  # a --world file outside --worlds-dir is an error here
    load_robot(args.robot_model)  # an unknown model: one line naming the known ones
    return GraphConfig(robots=args.robots, world=world, robot_model=args.robot_model, backend=args.backend,
                       mode=args.mode, dt=args.dt,
                       watchdog_timeout=args.watchdog, record_dir=record_dir, executor=args.executor,
                       ld_processes=args.ld_processes, compose=args.compose, sensing=args.sensing,
                       reposition=args.reposition, foxglove_port=args.foxglove, worlds_dir=worlds_dir)
