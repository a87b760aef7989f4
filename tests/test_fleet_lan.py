"""``flock fleet stop`` over the emulated radio LAN (``flock_testbeds.lan``), at 10 % loss each way on every robot link.

Three robots' LD nodes (``flock robot``), each in its own namespace, a plain client of the discovery server
in the workstation's namespace, where the simulator (real time), the trial manager and ``flock fleet`` run.
Each stop is given while a trial runs and robot 0 moves, from a ``FleetClient`` kept open there (discovered
before, publishing itself: ``relay=False``): every robot's LD node logs the halt within 0.5 s of the
command's first publication (its log stamp against the command's wall time: the same clock in every
namespace) and confirms it; the trial is aborted with the reason, a new one is refused, the status shows
every robot halted until the resume. Then the same with ``flock fleet stop`` / ``status`` / ``resume`` as
new processes: through the trial manager's relay (``trial_manager.fleet_relay``, the default) every robot
halts within 0.5 s of the command leaving, in every run; with ``--no-relay`` the process's own discovery
(0.5-1 s here) comes before any robot can hear it (within ``COLD_S``). The time from the process's launch
to the halts is printed too (Python's imports come first).
A robot whose link is cut is named as not reached (exit status 1); when its link comes back the trial
manager's latched copy halts it too. Needs root and ``ip netns`` (skipped otherwise), like tests/test_lan.py.
"""
from __future__ import annotations

import functools
import json
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterator

import pytest

from flock_bringup.discovery import lossy_link_env
from flock_testbeds.lan.cleanup import leftovers
from flock_testbeds.lan.control import DriverError, DriverProcess
from flock_testbeds.lan.graph import LanGraph, lan_graph
from flock_testbeds.lan.netns import WS, Lan, robot_host, unavailable

ROBOTS = 3
STOP_S = 0.5  # s: every robot halted this long after the command left (a discovered sender, or through the relay)
COLD_S = 3.0  # s: the same from a new ``flock fleet stop --no-relay``, whose discovery comes first (seen: 0.5-1 s)
RELAYED_RUNS = (7, 8)  # seeds of the trials stopped by a new ``flock fleet stop`` through the relay
STAMP = re.compile(r"\[(\d+\.\d+)\]")

pytestmark = pytest.mark.skipif(bool(unavailable()), reason=unavailable() or "runs")


@pytest.fixture
def lan() -> Iterator[Lan]:
    """Build a LAN of ROBOTS robots; afterwards check that it was removed."""
    made = Lan(robots=ROBOTS)
    made.start()
    try:
        yield made
    finally:
        made.close()
    assert leftovers(made.name) == [], f"LAN {made.name} left things behind"


def _wait_for(value: Callable[[], Any], timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    while True:
        found = value()
        if found is not None:
            return found
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


def _fleet(lan: Lan, graph: LanGraph, *args: str, timeout: float = 60.0) -> tuple[int, dict[str, Any], str]:
    """Run ``flock fleet ARGS --json`` in the workstation's namespace; (exit status, its JSON, its stderr)."""
    argv = [sys.executable, "-m", "flock_cli", "fleet", *args, "--json", "--discovery-server", graph.server]
    launched = time.time()
    proc = lan.run(WS, argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out, err = proc.communicate(timeout=timeout)
    lines = out.strip().splitlines()
    assert lines, f"flock fleet {' '.join(args)} printed nothing (status {proc.returncode}): {err[-2000:]}"
    return proc.returncode, dict(json.loads(lines[-1]), launched_wall=launched), err


def _fleet_status(lan: Lan, graph: LanGraph, attempts: int = 3) -> dict[str, Any]:
    """``flock fleet status --expect ROBOTS`` from a new process, asked again while it names a robot missing.

    Over the lossy LAN a fresh process can miss a robot's reply within its wait (it then lists the robot under
    "missing", as it should); a user asks again, and so does the test, a bounded number of times.
    """
    status: dict[str, Any] = {}
    for _ in range(attempts):
        status = _fleet(lan, graph, "status", "--expect", str(ROBOTS))[1]
        if not status.get("missing"):
            break
    return status


def _halt_logged(log: Path, reply: dict[str, Any]) -> float | None:
    """Return s from the command's first publication to the LD node's log line of its halt (None: not yet)."""
    needle = f"-> halted: fleet stop #{reply['seq']} from {reply['sender']}"
    text = log.read_text(errors="replace") if log.exists() else ""
    for line in text.splitlines():
        stamp = STAMP.search(line)
        if needle in line and stamp:
            return float(stamp.group(1)) - reply["sent_wall"]
    return None


class WarmFleet:
    """A ``FleetClient`` kept open in the workstation's namespace (discovered once), driven over stdin."""

    CODE = """
import json, sys
from trial_manager.fleet_client import FleetClient
ids = range(int(sys.argv[1]))
with FleetClient() as fleet:
    print(json.dumps(fleet.status(expected_ids=ids, wait=30.0).as_dict()), flush=True)
    for line in sys.stdin:
        op = line.strip()
        if op == "status":
            print(json.dumps(fleet.status(expected_ids=ids).as_dict()), flush=True)
        elif op in ("stop", "resume"):
            call = fleet.stop if op == "stop" else fleet.resume
            print(json.dumps(call(reason="lan test", expected_ids=ids, relay=False).as_dict()), flush=True)
        else:
            break
"""

    def __init__(self, lan: Lan, graph: LanGraph) -> None:
        env = dict(graph.workstation_env(), **lossy_link_env())
        self.proc = lan.run(WS, [sys.executable, "-c", self.CODE, str(ROBOTS)], env, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, bufsize=1)
        assert not self.read()["missing"], "the warm fleet client did not find every robot"

    def read(self) -> dict[str, Any]:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        assert line, f"the warm fleet client exited (status {self.proc.poll()})"
        return json.loads(line)

    def ask(self, op: str) -> dict[str, Any]:
        assert self.proc.stdin is not None
        self.proc.stdin.write(op + "\n")
        self.proc.stdin.flush()
        return self.read()

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.wait(timeout=20)


def _stop_while_moving(driver: DriverProcess, lan: Lan, graph: LanGraph, seed: int,
                       warm: WarmFleet | None, *options: str) -> dict[str, Any]:
    """Stop the fleet mid-trial and return the figures.

    The stop comes from ``warm``, else from ``flock fleet stop OPTIONS``; checked: the halt, the abort, the
    refusal and the status; then the resume.
    """
    driver.send(op="trial", seed=seed, theta=0.0, watch=0, timeout=600.0)
    driver.wait("trial_start", 30.0)
    driver.wait("wheels", 60.0, lambda e: e["moving"])
    if warm is not None:
        reply = warm.ask("stop")
    else:
        rc, reply, err = _fleet(lan, graph, "stop", "--expect", str(ROBOTS), "--reason", "lan test", *options)
        assert rc == 0, (reply, err)
        assert bool(reply["relayed_by"]) == ("--no-relay" not in options), reply
    assert sorted(reply["confirmed"]) == [str(k) for k in range(ROBOTS)] and reply["kept_by_manager"], reply
    halted = [_wait_for(functools.partial(_halt_logged, graph.log_dir / f"ld_node_{k}.log", reply), 10.0,
                        f"robot {k} never logged the halt") for k in range(ROBOTS)]
    with pytest.raises(DriverError, match=f"fleet stopped by {re.escape(reply['sender'])}: lan test"):
        driver.wait("trial", 60.0)
    with pytest.raises(DriverError, match=r"the fleet is stopped \(flock fleet resume\)"):
        driver.trial(seed + 100, wall_timeout=60.0)
    status = warm.ask("status") if warm is not None else _fleet_status(lan, graph)
    assert [r["state"] for r in status["robots"]] == ["halted"] * ROBOTS, status
    resumed = warm.ask("resume") if warm is not None else _fleet(lan, graph, "resume", "--expect", str(ROBOTS))[1]
    assert len(resumed["confirmed"]) == ROBOTS, resumed
    figures = {"halted_s": [round(h, 4) for h in halted],
               "confirmed_s": [reply["confirmed"][str(k)] for k in range(ROBOTS)], "discovery_s": reply["discovery_s"]}
    if warm is None:
        figures["from_launch_s"] = [round(h + reply["sent_wall"] - reply["launched_wall"], 4) for h in halted]
        figures["relayed_s"] = reply["relayed_s"]
    return figures


def _cut_robot_is_named(lan: Lan, graph: LanGraph) -> None:
    """Check that a robot whose link is cut is named as not reached and, back, halted by the manager's copy."""
    cut = ROBOTS - 1
    lan.cut(robot_host(cut))
    try:
        rc, reply, err = _fleet(lan, graph, "stop", "--expect", str(ROBOTS), "--timeout", "4")
    finally:
        lan.restore(robot_host(cut))
    assert rc == 1 and list(reply["unreached"]) == [str(cut)], (reply, err)
    assert sorted(reply["confirmed"]) == [str(k) for k in range(cut)], reply
    print(f"cut robot {cut}: {reply['unreached'][str(cut)]}")
    _wait_for(lambda: _halt_logged(graph.log_dir / f"ld_node_{cut}.log", reply), 30.0,
              f"robot {cut} was not halted by the trial manager's copy after its link came back")
    rc, resumed, err = _fleet(lan, graph, "resume", "--expect", str(ROBOTS))
    assert rc == 0, (resumed, err)


def _summary(label: str, runs: list[dict[str, Any]]) -> dict[str, float]:
    halted = [h for run in runs for h in run["halted_s"]]
    confirmed = [c for run in runs for c in run["confirmed_s"]]
    out = {"median_halt_s": statistics.median(halted), "max_halt_s": max(halted),
           "median_confirm_s": statistics.median(confirmed), "max_confirm_s": max(confirmed)}
    launched = [h for run in runs for h in run.get("from_launch_s", [])]
    if launched:
        out.update(median_from_launch_s=statistics.median(launched), max_from_launch_s=max(launched))
    print(f"{label}: {json.dumps(out)}; runs {json.dumps(runs)}")
    return out


def test_fleet_stop_halts_every_robot_over_a_lossy_lan(lan: Lan, ros_env_factory) -> None:
    with ros_env_factory(56):
        graph = LanGraph(lan, lan_graph(robots=ROBOTS, world="obs1", time_scale=2.0))
        with graph, DriverProcess(graph) as driver:
            driver.ready(timeout=90.0)
            warm = WarmFleet(lan, graph)
            try:
                clean = _summary("loss-free, warm client", [_stop_while_moving(driver, lan, graph, 3, warm)])
                for k in range(ROBOTS):
                    lan.set_loss(robot_host(k), 0.10)
                lossy = _summary("10 % loss each way, warm client",
                                 [_stop_while_moving(driver, lan, graph, seed, warm) for seed in (4, 5)])
            finally:
                warm.close()
            assert clean["max_halt_s"] <= STOP_S and lossy["max_halt_s"] <= STOP_S, (clean, lossy)
            relayed = _summary("10 % loss each way, flock fleet stop (a new process, through the trial manager)",
                               [_stop_while_moving(driver, lan, graph, seed, None) for seed in RELAYED_RUNS])
            cold = _summary("10 % loss each way, flock fleet stop --no-relay (a new process: its discovery first)",
                            [_stop_while_moving(driver, lan, graph, 10, None, "--no-relay")])
            assert relayed["max_halt_s"] <= STOP_S and cold["max_halt_s"] <= COLD_S, (relayed, cold)
            _cut_robot_is_named(lan, graph)
            assert lan.leaks() == 0
