"""``flock containers build|compose|up|down|status|trial``: the simulated swarm, one container per robot.

- ``build``   the image (``docker/build.sh``; with no registry, on the Debian-built base of ``docker/base.sh``);
- ``compose`` write the compose file of N robots (``flock_testbeds.containers.compose``);
- ``up``      write it under ``.cache/containers/<project>.yaml``, start it detached, wait until the trial manager
              sees every robot (printed with the seconds it took);
- ``trial``   ``flock run-trial ...`` in the manager's container against the containerised graph (``--plot`` is
              copied out to the host);
- ``down``    stop it (each robot first; SIGTERM, then SIGKILL after the grace period); results are kept in the
              volume unless ``--volumes``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from flock_cli.options import FORMATTER
from flock_testbeds.containers import docker_cli
from flock_testbeds.containers.compose import (
    DEFAULT_IMAGE,
    DEFAULT_SUBNET,
    PARTS,
    SwarmSpec,
    swarm_graph,
    write_compose,
)
from flocking_core.trial.task import F_DEFAULT_THETA
from flocking_ros.sensing_mode import SENSING_MODES, Sensing

PUBLIC_BASE = "python:3.11-slim-bookworm"


def add_swarm_options(parser: argparse.ArgumentParser) -> None:
    """Add the options of a containerised swarm (read them with ``swarm_spec``)."""
    parser.add_argument("--robots", type=int, default=10, help="robot containers")
    parser.add_argument("--world", default="obs1", metavar="NAME|PATH")
    parser.add_argument("--backend", default="batch", choices=("batch", "pybullet"))
    parser.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"))
    parser.add_argument("--sensing", default=Sensing.SIM.value, choices=SENSING_MODES)
    parser.add_argument("--subnet", default=DEFAULT_SUBNET, help="the swarm network's subnet (a private range)")
    parser.add_argument("--image", default=DEFAULT_IMAGE)
    parser.add_argument("--project", default="flock", help="compose project name")
    parser.add_argument("--part", default="all", choices=PARTS, help="several hosts: workstation (discovery server, "
                        "simulator, manager) on one, robots on the others")
    parser.add_argument("--robot-ids", default="", metavar="A-B|A,B,..", help="the robots of this host (default all)")
    parser.add_argument("--host-network", action="store_true", help="containers on the host's network (several "
                        "hosts; needs --server)")
    parser.add_argument("--server", default="", metavar="IP:PORT", help="the workstation's discovery server")


def parse_ids(text: str) -> tuple[int, ...]:
    """Parse "0-4" or "0,2,5" into robot ids; ValueError naming what is wrong."""
    ids: list[int] = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        first, sep, last = part.partition("-")
        try:
            ids += list(range(int(first), int(last) + 1)) if sep else [int(part)]
        except ValueError:
            raise ValueError(f"--robot-ids: '{part}' is not an id or a range A-B") from None
    return tuple(ids)


def swarm_spec(args: argparse.Namespace) -> SwarmSpec:
    """Return the checked ``SwarmSpec`` of the options."""
    from flock_bringup.graph_options import check_world

    check_world(args.world)
    graph = swarm_graph(robots=args.robots, world=args.world, backend=args.backend, mode=args.mode,
                        sensing=args.sensing)
    spec = SwarmSpec(graph=graph, subnet=args.subnet, image=args.image, part=args.part,
                     robot_ids=parse_ids(args.robot_ids), host_network=args.host_network, server=args.server)
    spec.check()
    return spec


def compose_file(project: str) -> Path:
    """Return where ``up`` keeps the compose file of ``project``."""
    root = Path(os.environ.get("LD_FLOCKING_ROOT", "."))
    return root / ".cache" / "containers" / f"{project}.yaml"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``containers`` sub-command."""
    top = sub.add_parser("containers", help="the simulated swarm in containers: one per robot, simulator, manager, "
                         "discovery server", formatter_class=FORMATTER)
    verbs = top.add_subparsers(dest="verb", metavar="VERB")
    verbs.required = True
    build = verbs.add_parser("build", help="build the image", formatter_class=FORMATTER)
    build.add_argument("--image", default=DEFAULT_IMAGE)
    build.add_argument("--base", default="auto", help=f"base image: auto ({PUBLIC_BASE} when it is here, else the "
                       "Debian-built flock-base:bookworm of docker/base.sh), or an image name")
    build.add_argument("--no-cache", action="store_true")
    build.set_defaults(func=cmd_build)
    compose = verbs.add_parser("compose", help="write the compose file", formatter_class=FORMATTER)
    add_swarm_options(compose)
    compose.add_argument("--out", default="-", help="file to write ('-' = stdout)")
    compose.set_defaults(func=cmd_compose)
    up = verbs.add_parser("up", help="start the swarm and wait until it is matched", formatter_class=FORMATTER)
    add_swarm_options(up)
    up.add_argument("--timeout", type=float, default=120.0, help="seconds to wait for the matched graph")
    up.set_defaults(func=cmd_up)
    for name, func, text in (("down", cmd_down, "stop and remove the swarm's containers"),
                             ("status", cmd_status, "list the swarm's containers and their health")):
        verb = verbs.add_parser(name, help=text, formatter_class=FORMATTER)
        verb.add_argument("--project", default="flock")
        verb.set_defaults(func=func)
    verbs.choices["down"].add_argument("--volumes", action="store_true", help="also remove the results volume")
    trial = verbs.add_parser("trial", help="flock run-trial in the manager's container", formatter_class=FORMATTER,
                             description="Run `flock run-trial` in the trial manager's container, against the "
                             "containerised graph.")
    trial.add_argument("--project", default="flock")
    trial.add_argument("--world", default="obs1", metavar="NAME|PATH")
    trial.add_argument("--theta", type=float, default=F_DEFAULT_THETA, help="failure probability per robot per 1 s")
    trial.add_argument("--seed", type=int, default=1)
    trial.add_argument("--timeout", type=float, default=600.0, help="simulated seconds before the trial times out")
    trial.add_argument("--set", nargs="+", default=[], metavar="NAME=VALUE", help="override single LD parameters")
    trial.add_argument("--json", action="store_true", help="print the result as one JSON object")
    trial.add_argument("--plot", metavar="FILE.png", help="draw the trial; the picture is copied to the host")
    trial.add_argument("--from-host", action="store_true", help="run flock run-trial here, on the host, as a client "
                       "of the swarm's discovery server (the host is on the bridge), not in the manager's container")
    trial.set_defaults(func=cmd_trial)


def cmd_build(args: argparse.Namespace) -> int:
    """Build the image with docker/build.sh; print its JSON line."""
    root = Path(os.environ.get("LD_FLOCKING_ROOT", "."))
    command = ["bash", str(root / "docker" / "build.sh"), "--tag", args.image]
    if args.base == "auto":
        have_public = docker_cli.run(["docker", "image", "inspect", PUBLIC_BASE], check=False).returncode == 0
        command += [] if have_public else ["--local-base"]
    else:
        command += ["--base", args.base]
    command += ["--no-cache"] if args.no_cache else []
    return os.spawnvp(os.P_WAIT, "bash", command)


def cmd_compose(args: argparse.Namespace) -> int:
    """Write the compose file."""
    spec = swarm_spec(args)
    if args.out == "-":
        import yaml

        from flock_testbeds.containers.compose import compose_spec

        sys.stdout.write(yaml.safe_dump(compose_spec(spec), sort_keys=False, width=120))
    else:
        write_compose(spec, args.out)
    return 0


def cmd_up(args: argparse.Namespace) -> int:
    """Start the swarm detached, then wait in the manager's container until every robot is matched."""
    import time

    spec = swarm_spec(args)
    path = compose_file(args.project)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_compose(spec, path)
    start = time.monotonic()
    docker_cli.compose(args.project, str(path), "up", "-d", "--remove-orphans", timeout=600)
    started = time.monotonic()
    if spec.part == "robots":  # the manager is on another host: flock containers up there waits for these robots
        ids = list(spec.robot_ids or range(spec.graph.robots))
        print(json.dumps({"started": ids, "up_s": round(started - start, 2), "compose_file": str(path)}))
        return 0
    ready = wait_matched(args.project, str(path), spec.graph.robots, args.timeout)
    print(json.dumps(dict(ready, up_s=round(started - start, 2), matched_after_start_s=round(
        time.monotonic() - started, 2), compose_file=str(path))))
    return 0 if ready.get("ready") else 1


def wait_matched(project: str, file: str, robots: int, timeout: float) -> dict[str, object]:
    """Run the ``ready`` probe in the manager's container; return its JSON line."""
    manager = docker_cli.container_id(project, file, "manager")
    probe = ["python", "-m", "flock_testbeds.containers.probe", "ready", "--robots", str(robots),
             "--timeout", str(timeout)]
    done = docker_cli.run(["docker", "exec", manager, "/opt/flock/docker/entrypoint.sh", *probe],
                          timeout=timeout + 60, check=False)
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if not lines:
        raise docker_cli.DockerError(f"the readiness check printed nothing: {done.stderr.strip()[-400:]}")
    return json.loads(lines[-1])


def cmd_down(args: argparse.Namespace) -> int:
    """Stop the swarm: robots first (they depend on the simulator), then the rest."""
    path = compose_file(args.project)
    if not path.exists():
        raise ValueError(f"no swarm '{args.project}' was started here ({path} is missing)")
    docker_cli.compose(args.project, str(path), "down", *(["--volumes"] if args.volumes else []), timeout=300)
    return 0


def cmd_status(args: argparse.Namespace) -> int:
    """Print the swarm's containers (compose ps)."""
    path = compose_file(args.project)
    if not path.exists():
        raise ValueError(f"no swarm '{args.project}' was started here ({path} is missing)")
    print(docker_cli.compose(args.project, str(path), "ps", timeout=60).stdout, end="")
    return 0


def cmd_trial(args: argparse.Namespace) -> int:
    """Run flock run-trial in the manager's container (or here, ``--from-host``); copy its picture out."""
    path = compose_file(args.project)
    forwarded = ["--world", args.world, "--theta", str(args.theta), "--seed", str(args.seed), "--timeout",
                 str(args.timeout), *(["--set", *args.set] if args.set else []), *(["--json"] if args.json else [])]
    if args.from_host:
        return trial_from_host(path, forwarded, args.plot)
    manager = docker_cli.container_id(args.project, str(path), "manager")
    forwarded += ["--plot", "/tmp/flock_trial.png"] if args.plot else []
    command = ["docker", "exec", manager, "/opt/flock/docker/entrypoint.sh", "run-trial", *forwarded]
    status = os.spawnvp(os.P_WAIT, "docker", command)
    if args.plot and status == 0:
        docker_cli.run(["docker", "cp", f"{manager}:/tmp/flock_trial.png", args.plot])
        print(f"flock containers trial: picture in {args.plot}", file=sys.stderr)
    return status


def trial_from_host(path: Path, forwarded: list[str], plot: str | None) -> int:
    """Run flock run-trial in this process as a super client of the swarm's discovery server."""
    import yaml

    from flock_bringup.discovery import client_env

    if plot:
        raise ValueError("--plot with --from-host: the trial's bag is in the manager's volume; drop --from-host")
    if not path.exists():
        raise ValueError(f"no swarm was started here ({path} is missing)")
    services = (yaml.safe_load(path.read_text(encoding="utf-8")) or {}).get("services", {})
    server = services.get("manager", {}).get("environment", {}).get("FLOCK_DISCOVERY_SERVER", "")
    if not server:
        raise ValueError(f"{path} has no manager service (the workstation runs on another host)")
    env = dict(os.environ, **client_env(server=server, super_client=True), FASTDDS_BUILTIN_TRANSPORTS="UDPv4")
    command = [sys.executable, "-m", "flock_cli", "run-trial", *forwarded, "--find-timeout", "10"]
    return os.spawnvpe(os.P_WAIT, command[0], command, env)
