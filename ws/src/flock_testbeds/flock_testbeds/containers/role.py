"""A container's role: ``python -m flock_testbeds.containers.role ROLE [OPTIONS]`` (the image's entry point).

Node roles are exec'd in place of this process, so the node gets ``docker stop``'s SIGTERM itself:
  discovery  the Fast DDS discovery server (``--port``, UDP 11811);
  sim        the simulator; manager, camera, tracker, view: the trial manager, the synthetic overhead camera, the
             tracker, the live view. Their command lines and ROS parameters are those of ``flock up``
             (``flock_bringup.graph.graph_commands`` of the same graph options), so a containerised trial is the trial
             that ``flock run-trial`` runs in one machine;
  robot      one robot's LD node, ``flock robot --id K`` on the simulator's clock (lockstep: acting on complete
             cycles only, as in ``flock up``).
Anything else runs as a super client of the discovery server: a program on the PATH (``python ...``, ``bash``)
is exec'd, any other word is a ``flock`` command (``run-trial ...``).
Every role but discovery joins the server named by ``--discovery-server`` or ``FLOCK_DISCOVERY_SERVER``; the
workstation roles as super clients (the trial manager counts every robot's endpoints). The role is written to
``/tmp/flock_role`` for the healthcheck (``docker/healthcheck.py``). A bad option is one line and status 2.
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence

from flock_bringup.discovery import DEFAULT_PORT, client_env, lossy_link_env, parse_endpoint

# role -> the process of flock_bringup.graph.graph_commands it runs
GRAPH_ROLES = {"sim": "swarm_sim", "manager": "trial_manager", "camera": "overhead_camera",
               "tracker": "overhead_tracker", "view": "lab_view"}
ROLES = ("discovery", "robot", *GRAPH_ROLES)
ROLE_FILE = "/tmp/flock_role"
PORT_FILE = "/tmp/flock_port"


def parser(role: str = "") -> argparse.ArgumentParser:
    """Return the role command's parser; the graph options only for the graph roles (``role`` '': all of them).

    A robot or discovery container does without them: ``flock_cli.options`` imports the engine's modules (half a
    second of CPU), and ten robot containers start at once on a small host.
    """
    out = argparse.ArgumentParser(prog="flock-container", formatter_class=argparse.ArgumentDefaultsHelpFormatter,
                                  description="Run one role of the simulated swarm in this container: "
                                  + ", ".join(ROLES) + "; anything else is a flock command (e.g. run-trial).")
    out.add_argument("role", choices=ROLES)
    if role in GRAPH_ROLES or not role:
        from flock_bringup.graph_options import add_graph_options

        out.add_argument("--world", default="obs1", metavar="NAME|PATH")
        add_graph_options(out)
    else:
        out.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"),
                         help="robot: lockstep (act on complete cycles) or realtime")
    out.add_argument("--id", type=int, default=-1, dest="robot_id", metavar="K", help="robot index (role robot)")
    out.add_argument("--record-dir", default="", help="manager: record trials and results.jsonl here")
    out.add_argument("--discovery-server", default=os.environ.get("FLOCK_DISCOVERY_SERVER", ""),
                     metavar="HOST:PORT", help="the discovery server to join (default $FLOCK_DISCOVERY_SERVER)")
    out.add_argument("--port", type=int, default=DEFAULT_PORT, help="discovery: the UDP port to listen on")
    return out


def role_command(args: argparse.Namespace) -> tuple[list[str], dict[str, str]]:
    """Return the command line and the extra environment of ``args.role``; ValueError when an option is bad."""
    if args.role == "discovery":
        from flock_bringup.discovery import server_command

        parse_endpoint(f"0.0.0.0:{args.port}")  # checks the port
        return server_command("0.0.0.0", args.port), {}
    if not args.discovery_server:
        raise ValueError(f"role {args.role}: no discovery server (--discovery-server HOST:PORT or "
                         "FLOCK_DISCOVERY_SERVER)")
    env = dict(client_env(server=args.discovery_server, super_client=args.role != "robot"), **lossy_link_env())
    if args.role == "robot":
        if args.robot_id < 0:
            raise ValueError("role robot needs --id K (the robot's index)")
        from flock_bringup.graph import robot_command
        from flock_bringup.graph_config import GraphConfig

        wait = 0.0 if args.mode == "lockstep" else 0.05  # lockstep: act on complete cycles only, as in flock up
        graph = GraphConfig(mode=args.mode, companion_wait=wait)
        return robot_command(graph, args.robot_id, args.discovery_server, sim_time=True), env
    from flock_bringup.graph import graph_commands
    from flock_bringup.graph_options import check_world, graph_config

    check_world(args.world)
    config = graph_config(args, args.world, args.record_dir)
    config.include_ld = False
    commands = graph_commands(config)
    name = GRAPH_ROLES[args.role]
    if name not in commands:
        raise ValueError(f"role {args.role}: this graph has no {name} (camera and tracker need --sensing tracker, "
                         "view needs --foxglove)")
    return commands[name], env


def write_marker(path: str, text: str) -> None:
    """Write ``text`` to ``path`` (the healthcheck's evidence of the role); an OSError is ignored."""
    try:
        with open(path, "w", encoding="ascii") as out:
            out.write(text)
    except OSError:
        pass


def run_command(argv: Sequence[str]) -> int:
    """Run ``argv`` as a super client of ``FLOCK_DISCOVERY_SERVER`` (when set): a program, or a flock command."""
    import shutil

    server = os.environ.get("FLOCK_DISCOVERY_SERVER", "")
    if server:
        os.environ.update(client_env(server=server, super_client=True))
    if not os.path.exists(ROLE_FILE):
        write_marker(ROLE_FILE, "command")
    command = list(argv) if shutil.which(argv[0]) else [sys.executable, "-m", "flock_cli", *argv]
    os.execvp(command[0], command)
    return 0  # not reached


def main(argv: Sequence[str] | None = None) -> int:
    """Exec the role's process (status 2 on a bad option), or run a flock command."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and not argv[0].startswith("-") and argv[0] not in ROLES:
        return run_command(argv)
    args = parser(argv[0] if argv else "").parse_args(argv)
    try:
        command, env = role_command(args)
    except (ValueError, OSError) as error:  # WorldError and ParameterError are ValueErrors
        print(f"flock-container {args.role}: error: {error}", file=sys.stderr)
        return 2
    write_marker(ROLE_FILE, args.role)
    if args.role == "discovery":
        write_marker(PORT_FILE, str(args.port))
    print(f"flock-container {args.role}: {' '.join(command)}", file=sys.stderr, flush=True)
    os.execvpe(command[0], command, dict(os.environ, **env))
    return 0  # not reached


if __name__ == "__main__":
    sys.exit(main())
