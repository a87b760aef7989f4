"""``flock robot``: one robot's LD node in the foreground, as each robot's computer runs it.

    flock robot --id 3 --config robot.yaml --discovery-server 10.0.0.1:11811

runs the LD node of robot 3 (namespace ``/robot_3``; ``ld_flocking.node``) in this process until
SIGINT, SIGTERM or SIGHUP, then commands zero to the base and exits with status 0. Settings come
from the robot YAML (``--config``; see ``ld_flocking/config/robot.yaml``), overridden by the
command-line options; ``--params`` (an LD parameter YAML) replaces the config's ``ld`` section.
Discovery is set through the standard environment variables (``flock_cli.discovery.client_env``)
before ROS starts: a discovery server (a robot is a plain client) or static peers; multicast otherwise.
A bad option or file is one line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from flock_cli.discovery import WRITER_HEARTBEAT_S
from flock_cli.options import FORMATTER

CONFIG_KEYS = ("robot_model", "base", "max_sensing_age", "companion_wait", "ld")
BASE_CHOICES = ("wheels", "twist")  # flocking_core.ld.actuation.BASES (not imported: flock --help stays light)
AGE_RANGE = (0.02, 10.0)  # s: the LD node's max_sensing_age range
WAIT_RANGE = (0.0, 1.0)  # s: the LD node's companion_wait range
# s: a robot on a radio link acts on a cycle whose companions were lost, 50 ms after its range_bearing
# (the node's own default, 0, waits for all four inputs: what lockstep simulation needs).
ROBOT_COMPANION_WAIT = 0.05


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``robot`` sub-command."""
    parser = sub.add_parser(
        "robot", help="run one robot's LD node (namespace /robot_K) until SIGINT/SIGTERM",
        description="Run one robot's LD node in the foreground, as on the robot's computer: commands clamped "
        "to the robot model's limits, bad inputs refused, the base stopped on stale sensing, on failure and "
        "on SIGINT/SIGTERM/SIGHUP (then exit status 0).", formatter_class=FORMATTER)
    parser.add_argument("--id", type=int, required=True, dest="robot_id", metavar="K",
                        help="this robot's index in the swarm (namespace /robot_K)")
    parser.add_argument("--robot-model", help="robot model name or YAML path (default: the config's, else moorebot)")
    parser.add_argument("--config", metavar="ROBOT.yaml", help="robot settings: " + ", ".join(CONFIG_KEYS)
                        + " (a mapping of LD parameters)")
    parser.add_argument("--params", metavar="LD.yaml", help="LD parameters (replaces the config's ld section)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--discovery-server", metavar="HOST:PORT", help="Fast DDS discovery server to join")
    where.add_argument("--peers", metavar="H1,H2", help="static discovery peers (hosts), no multicast")
    parser.add_argument("--max-sensing-age", type=float, metavar="S",
                        help="stop the base when the freshest sensing is older (s; node default 0.3)")
    parser.add_argument("--companion-wait", type=float, metavar="S",
                        help="0: act only on complete cycles (lockstep); > 0: act at most S s after a new "
                        "range_bearing with the freshest other inputs (lossy link; default 0.05)")
    parser.add_argument("--writer-heartbeat", type=float, default=WRITER_HEARTBEAT_S, metavar="S",
                        help="reliable writers' heartbeat period (s; 0 = Fast DDS's 3 s): a lost command is "
                        "repaired at once")
    parser.add_argument("--base", choices=BASE_CHOICES, help="base convention (default: the robot model's)")
    parser.add_argument("--use-sim-time", action="store_true",
                        help="run on the simulator's /clock (a simulated swarm), not the wall clock")
    parser.set_defaults(func=run)


def load_robot_config(path: str) -> dict[str, Any]:
    """Read and validate a robot YAML; return its settings (``ld`` as LDParams). ValueError naming what is wrong."""
    from flocking_core.checks import ModelError, mapping, number, read_yaml
    from flocking_core.ld.params import LDParams, ParameterError

    data = read_yaml(Path(path))
    data = mapping({} if data is None else data, path)
    unknown = sorted(str(key) for key in set(data) - set(CONFIG_KEYS))
    if unknown:
        raise ModelError(f"{path}: unknown key(s) {', '.join(unknown)} (known: {', '.join(CONFIG_KEYS)})")
    out: dict[str, Any] = {}
    if "robot_model" in data:
        if not isinstance(data["robot_model"], str) or not data["robot_model"]:
            raise ModelError(f"{path}: robot_model: expected a robot model name or YAML path, "
                             f"got {data['robot_model']!r}")
        out["robot_model"] = data["robot_model"]
    if "base" in data:
        if data["base"] not in BASE_CHOICES + ("",):
            raise ModelError(f"{path}: base: expected one of {', '.join(BASE_CHOICES)}, got {data['base']!r}")
        out["base"] = data["base"]
    if "max_sensing_age" in data:
        out["max_sensing_age"] = number(data["max_sensing_age"], f"{path}: max_sensing_age", *AGE_RANGE)
    if "companion_wait" in data:
        out["companion_wait"] = number(data["companion_wait"], f"{path}: companion_wait", *WAIT_RANGE)
    if "ld" in data:
        try:
            out["ld"] = LDParams.from_mapping(mapping({} if data["ld"] is None else data["ld"], f"{path}: ld"))
        except ParameterError as error:
            raise ModelError(f"{path}: ld: {error}") from None
    return out


def robot_settings(args: argparse.Namespace) -> dict[str, Any]:
    """Merge the config file and the options (options win) into checked settings; ValueError if one is bad."""
    from flocking_core.checks import number
    from flocking_core.ld.params import load_params_yaml
    from flocking_core.ld.robot import load_robot

    if args.robot_id < 0:
        raise ValueError(f"--id must be a non-negative robot index, got {args.robot_id}")
    settings = load_robot_config(args.config) if args.config else {}
    if args.robot_model:
        settings["robot_model"] = args.robot_model
    if args.base:
        settings["base"] = args.base
    if args.max_sensing_age is not None:
        settings["max_sensing_age"] = number(args.max_sensing_age, "--max-sensing-age", *AGE_RANGE)
    if args.companion_wait is not None:
        settings["companion_wait"] = number(args.companion_wait, "--companion-wait", *WAIT_RANGE)
    if args.params:
        settings["ld"] = load_params_yaml(args.params)
    settings.setdefault("robot_model", "moorebot")
    model = load_robot(settings["robot_model"])  # an unknown model: ModelError naming the known ones
    settings.setdefault("base", model.base)
    settings.setdefault("companion_wait", ROBOT_COMPANION_WAIT)
    age, wait = settings.get("max_sensing_age", 0.3), settings["companion_wait"]
    if wait >= age:
        raise ValueError(f"companion_wait ({wait} s) must be shorter than max_sensing_age ({age} s)")
    return settings


def run(args: argparse.Namespace) -> int:
    """Run robot ``--id``'s LD node until a stop signal; returns the exit status."""
    from flock_cli.discovery import check_discovery_range, client_env, lossy_link_env

    settings = robot_settings(args)
    peers = [p for p in (args.peers or "").split(",") if p.strip()]
    env = client_env(server=args.discovery_server or "", peers=peers)
    if peers:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # static peers only: nothing multicast on the radio
    check_discovery_range(dict(os.environ, **env))
    env.update(lossy_link_env(args.writer_heartbeat))
    os.environ.update(env)  # read by rclpy.init
    from flocking_ros.shm import clean_stale_shm

    clean_stale_shm()  # Fast DDS segments of killed processes (a robot's node restarted after a crash)

    from rclpy.parameter import Parameter

    from flocking_ros.adapter import ld_ros_value
    from ld_flocking.node import LDNode
    from ld_flocking.run import run_robots

    overrides = [Parameter(name, value=settings[name]) for name in ("robot_model", "base", "max_sensing_age",
                                                                    "companion_wait") if name in settings]
    if args.use_sim_time:
        overrides.append(Parameter("use_sim_time", value=True))
    if "ld" in settings:
        overrides += [Parameter(name, value=ld_ros_value(name, value))
                      for name, value in settings["ld"].as_dict().items()]
    discovery = ", ".join(f"{k}={v}" for k, v in env.items()) or "multicast (no discovery server or peers)"
    print(f"flock robot: robot {args.robot_id} ({settings['robot_model']}, {settings['base']} base), "
          f"discovery {discovery}; SIGINT/SIGTERM stops it", file=sys.stderr, flush=True)

    def make_node(k: int) -> LDNode:
        return LDNode(k, settings["robot_model"], parameter_overrides=overrides)

    return run_robots("flock robot", [args.robot_id], make_node)
