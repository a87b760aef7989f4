"""``flock fleet``: every robot's state at a glance, and a stop (and resume) of the whole fleet.

    flock fleet status --expect 10                     # one line per robot; robots 0..9 not seen named
    flock fleet stop --reason "person in the arena"    # every robot halted (zero, through new trials)
    flock fleet resume

``status`` prints per robot: id, state, sensing age, base (with its link state when it is not ok),
commands clipped and inputs refused, and the host its LD node runs on; the expected robots not seen are
named on the last line and make the exit status 1. ``stop`` / ``resume`` send a fleet command
(``trial_manager.fleet_client.FleetClient``) and print each robot's confirmation latency (wall s from the
command leaving to the robot's status showing it applied); a robot that did not confirm within
``--timeout`` is named with why, and the exit status is 1. The command goes first to this host's trial
manager over a local socket (``trial_manager.fleet_relay``: the robots have discovered its writer already,
so they stop within 0.5 s even on the lossy LAN, where this new process's own discovery takes 0.5-1 s); with
no trial manager on this host (or ``--no-relay``) the process publishes it itself, and says so in one line.
Either way the process also publishes it and confirms through the robots' statuses. The trial manager keeps
the latest command for robots that start later, and refuses trials while the fleet is stopped
(``trial_manager.fleet_state``).
Discovery as for ``flock robot``: ``--discovery-server HOST:PORT`` (a super client: it sees the whole
graph) or ``--peers``; multicast otherwise. Reliable writers get a short heartbeat
(``flock_bringup.discovery.lossy_link_env``), so a command lost on a radio link is repaired at once.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from flock_bringup.discovery import WRITER_HEARTBEAT_S
from flock_cli.formatter import FORMATTER

MANAGER_LINES = {True: "the trial manager keeps it for robots that start later",
                 False: "the trial manager did not confirm it: a robot that starts later may not get it",
                 None: "no trial manager seen: a robot that starts later will not get it"}


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``fleet`` sub-command and its actions."""
    fleet = sub.add_parser("fleet", help="every robot's status; stop or resume the whole fleet",
                           formatter_class=FORMATTER, description="Show every LD node's status, or halt every "
                           "robot (zero command, kept through new trials) until a resume.")
    actions = fleet.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    status = actions.add_parser("status", help="one line per robot: state, sensing age, base, counts, host",
                                formatter_class=FORMATTER)
    status.add_argument("--wait", type=float, default=4.0, metavar="S", help="s to look for robots and their status")
    status.add_argument("--json", action="store_true", help="print one JSON object instead of lines")
    status.set_defaults(func=cmd_status)
    for name, verb in (("stop", "halt"), ("resume", "resume")):
        parser = actions.add_parser(name, help=f"{verb} every robot (or --ids) and wait for each to confirm",
                                    formatter_class=FORMATTER)
        parser.add_argument("--reason", default="", help="why (in the robots' logs and the aborted trial's record)")
        parser.add_argument("--timeout", type=float, default=5.0, metavar="S",
                            help="s to wait for the robots' confirmations (with finding them: up to 3 s)")
        parser.add_argument("--json", action="store_true", help="print one JSON object instead of lines")
        parser.add_argument("--no-relay", action="store_true", help="publish from this process only, not "
                            "through this host's trial manager (whose writer the robots have discovered already)")
        parser.set_defaults(func=cmd_command, halt=name == "stop")
    for parser in (status, *(actions.choices[n] for n in ("stop", "resume"))):
        _add_common(parser)


def _add_common(parser: argparse.ArgumentParser) -> None:
    robots = parser.add_mutually_exclusive_group()
    robots.add_argument("--expect", type=int, metavar="N", help="robots 0..N-1 are expected (named when not seen)")
    robots.add_argument("--ids", metavar="0,1,2", help="these robots (stop/resume: only these are commanded)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--discovery-server", metavar="HOST:PORT", help="Fast DDS discovery server to join")
    where.add_argument("--peers", metavar="H1,H2", help="static discovery peers (hosts), no multicast")
    parser.add_argument("--writer-heartbeat", type=float, default=WRITER_HEARTBEAT_S, metavar="S",
                        help="reliable writers' heartbeat period (s; 0 = Fast DDS's 3 s)")


def parse_ids(text: str) -> list[int]:
    """Parse "0,1,2" into robot ids; ValueError naming the bad one."""
    ids = []
    for part in text.split(","):
        if not part.strip():
            continue
        if not part.strip().isdigit():
            raise ValueError(f"--ids: '{part.strip()}' is not a robot id (a non-negative integer)")
        ids.append(int(part))
    if not ids:
        raise ValueError("--ids: no robot id given")
    return sorted(set(ids))


def selected(args: argparse.Namespace) -> tuple[list[int] | None, list[int]]:
    """Return (the ids named by --ids or None, the ids expected: --ids or 0..--expect-1)."""
    if args.ids is not None:
        ids = parse_ids(args.ids)
        return ids, ids
    if args.expect is not None:
        if not 0 <= args.expect <= 10000:
            raise ValueError(f"--expect must be in 0..10000, got {args.expect}")
        return None, list(range(args.expect))
    return None, []


def set_discovery(args: argparse.Namespace) -> None:
    """Set this process's discovery (and writer heartbeat) environment before rclpy starts."""
    from flock_bringup.discovery import check_discovery_range, client_env, lossy_link_env

    peers = [p for p in (args.peers or "").split(",") if p.strip()]
    env = client_env(server=args.discovery_server or "", peers=peers, super_client=True)
    if peers:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # static peers only, as flock robot does
    check_discovery_range(dict(os.environ, **env))
    env.update(lossy_link_env(args.writer_heartbeat))
    os.environ.update(env)


def status_line(robot: Any) -> str:
    """One robot's line of ``flock fleet status``."""
    age = f"{robot.sensing_age:.2f} s" if robot.sensing_age >= 0 else "none"
    base = robot.base or "?"
    if robot.base_state and robot.base_state != "ok":
        base += f" ({robot.base_state})"
    return (f"robot {robot.robot_id:>3}  {robot.state:<8} sensing {age:<8} base {base}  "
            f"clipped {robot.clamped} refused {robot.refused}  host {robot.host or '?'}")


def cmd_status(args: argparse.Namespace) -> int:
    """Print the fleet's status; exit status 1 when an expected robot was not seen."""
    named, expected = selected(args)
    if not 0.1 <= args.wait <= 600.0:
        raise ValueError(f"--wait must be in [0.1, 600] s, got {args.wait}")
    set_discovery(args)
    from trial_manager.fleet_client import FleetClient

    with FleetClient() as fleet:
        report = fleet.status(expected_ids=expected, wait=args.wait)
    robots = [r for r in report.robots if named is None or r.robot_id in named]
    if args.json:
        print(json.dumps({"robots": [vars(r) for r in robots], "missing": report.missing}))
    else:
        for robot in robots:
            print(status_line(robot))
        if not robots:
            print("no robot seen")
        if report.missing:
            print(f"not seen: robots {', '.join(map(str, report.missing))}")
    return 1 if report.missing else 0


def cmd_command(args: argparse.Namespace) -> int:
    """Stop or resume the fleet; print each robot's confirmation; exit status 1 when one was not reached."""
    named, expected = selected(args)
    early = None
    if not args.no_relay:  # to this host's trial manager at once: no ROS participant to start and be discovered
        from trial_manager.fleet_records import next_seq
        from trial_manager.fleet_wire import relay_first

        reason = args.reason or f"flock fleet {'stop' if args.halt else 'resume'}"
        early = relay_first(args.halt, named, reason, next_seq(0))
    set_discovery(args)
    from trial_manager.fleet_client import FleetClient

    with FleetClient() as fleet:
        call = fleet.stop if args.halt else fleet.resume
        reply = call(ids=named, reason=args.reason, timeout=args.timeout, expected_ids=expected,
                     relay=not args.no_relay, early=early)
    verb = "halted" if args.halt else "resumed"
    if args.json:
        print(json.dumps(reply.as_dict()))
    else:
        for k, latency in sorted(reply.confirmed.items()):
            print(f"robot {k:>3}  {verb} in {latency:.3f} s")
        for k, why in sorted(reply.unreached.items()):
            print(f"robot {k:>3}  NOT REACHED: {why}")
        if not reply.targets:
            print("no robot seen")
        print(f"sent through {reply.relayed_by} (its answer in {reply.relayed_s:.3f} s)" if reply.relayed_by
              else reply.relay_note or "published from this client (--no-relay)")
        print(MANAGER_LINES[reply.kept_by_manager])
        print(f"{len(reply.confirmed)} of {len(reply.targets)} robots {verb} ({reply.sender} #{reply.seq}; the "
              f"latencies include {reply.discovery_s:.3f} s of this client's discovery)", file=sys.stderr)
    return 0 if reply.ok and reply.targets else 1
