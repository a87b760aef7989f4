"""The emulated radio LAN (flock_testbeds.lan): namespaces, loss, link cuts, and the lab running over it.

Needs root and ``ip netns`` (skipped otherwise); ``iptables`` is installed by scripts/setup.sh as root.
Every test builds its own LAN and checks that nothing of it is left afterwards.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from typing import Callable, Iterator

import pytest

from flock_bench.lan import link_cut
from flock_testbeds.lan.cleanup import leftovers
from flock_testbeds.lan.control import DriverProcess, sensing_fractions
from flock_testbeds.lan.graph import LanGraph, lan_graph
from flock_testbeds.lan.netns import WS, Lan, robot_host


def _skip_reason() -> str:
    """Why these tests cannot run here ('' when they can)."""
    if os.geteuid() != 0:
        return "needs root (network namespaces)"
    try:
        probe = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    except FileNotFoundError:
        return "no 'ip' command (iproute2)"
    return "" if probe.returncode == 0 else f"'ip netns' unavailable: {probe.stderr.strip()}"


pytestmark = pytest.mark.skipif(bool(_skip_reason()), reason=_skip_reason() or "runs")


def _root_state() -> tuple[str, list[str], str]:
    """Return the root namespace's routes, interface names and FORWARD rules (a closed LAN changes none)."""
    routes = subprocess.run(["ip", "route", "show", "table", "all"], capture_output=True, text=True).stdout
    links = sorted(line.split(":")[1].strip().split("@")[0] for line in
                   subprocess.run(["ip", "-o", "link", "show"], capture_output=True, text=True).stdout.splitlines())
    forward = subprocess.run(["iptables", "-w", "-S", "FORWARD"], capture_output=True, text=True).stdout
    return routes, links, forward


@pytest.fixture
def lan_factory() -> Iterator:
    """Build LANs for a test; afterwards check that each was removed and the root namespace is as before."""
    before = _root_state()
    made: list[Lan] = []

    def make(robots: int) -> Lan:
        lan = Lan(robots=robots)
        made.append(lan)
        return lan.start()

    yield make
    for lan in made:
        lan.close()
    for lan in made:
        assert leftovers(lan.name) == [], f"LAN {lan.name} left things behind"
    assert _root_state() == before, "the root namespace's routes, links or FORWARD rules changed"


def _wait_until(done: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``done`` every 0.05 s until it is true; AssertionError naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


def _probe(lan: Lan, host: str, port: int, count: int) -> tuple[subprocess.Popen, subprocess.Popen]:
    """Start a UDP echo on the workstation and a sender of ``count`` datagrams on ``host``."""
    python = sys.executable
    echo = lan.run(WS, [python, "-m", "flock_testbeds.lan.probe", "echo", "--port", str(port), "--seconds", "20"],
                   stdout=subprocess.PIPE, text=True)
    _wait_until(lambda: f":{port} " in lan.exec(WS, "ss", "-H", "-n", "-l", "-u").stdout or echo.poll() is not None,
                60.0, f"the echo side never bound UDP port {port}")
    send = lan.run(host, [python, "-m", "flock_testbeds.lan.probe", "send", lan.ip(WS), "--port", str(port),
                          "--count", str(count), "--interval", "0.01"], stdout=subprocess.PIPE, text=True)
    return echo, send


def test_lan_namespaces_loss_and_cleanup(lan_factory) -> None:
    """Namespaces on the subnet only; 10 % loss each way drops about that; a clean link drops nothing."""
    lan = lan_factory(2)
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    for host in lan.hosts:
        assert lan.netns(host) in listed
        routes = lan.routes(host)
        assert not [r for r in routes if r.startswith("default")], routes
        assert lan.exec(host, "ip", "-4", "-o", "addr").stdout.count("inet ") == 2  # lo and eth0 only
        assert lan.ip(host) in lan.exec(host, "ip", "-4", "-o", "addr", "show", "eth0").stdout
    lan.set_loss(robot_host(0), 0.10)
    assert len(lan.loss_rules(robot_host(0))) == 2 and lan.loss_rules(robot_host(1)) == []
    count = 300
    lossy = _probe(lan, robot_host(0), 9100, count)
    clean = _probe(lan, robot_host(1), 9101, count)
    results = [json.loads(p.communicate(timeout=60)[0]) for pair in (lossy, clean) for p in pair]
    (lossy_echo, lossy_send, clean_echo, clean_send) = results
    one_way = 1.0 - lossy_echo["received"] / count  # robot -> workstation: one drop rule
    round_trip = 1.0 - lossy_send["echoed"] / count  # both rules: 1 - 0.9 ** 2 = 19 % expected
    assert 0.02 <= one_way <= 0.22, results  # mean 10 %, sd 1.7 %
    assert 0.07 <= round_trip <= 0.33, results  # mean 19 %, sd 2.3 %
    assert clean_echo["received"] >= count - 2 and clean_send["echoed"] >= count - 2, results
    lan.set_loss(robot_host(0), 0.0)
    assert lan.loss_rules(robot_host(0)) == []
    blocked = lan.exec(robot_host(0), sys.executable, "-c",
                       "import socket; socket.socket(socket.AF_INET, socket.SOCK_DGRAM).sendto(b'x', ('192.0.2.9', 9))",
                       check=False)
    assert "unreachable" in blocked.stderr  # no route out of the subnet
    assert lan.leaks() == 0


def test_lossy_realtime_trial_and_link_cut(lan_factory, ros_env_factory) -> None:
    """Run 3 LD nodes over 10 % loss each way: a trial completes, each gets >= 83 % of its sensing cycles.

    ``flock bench lan`` holds the issue's 85 % over 20 trials of 10 robots; one trial here has about 330
    cycles, whose binomial spread at 10 % loss is 1.7 %, so 83 % is the bound that cannot flake.

    Then a cut link stops its robot within 0.5 s (the simulator's wheels), and it moves within 5 s of the restore.
    """
    robots = 3
    with ros_env_factory(17):
        lan = lan_factory(robots)
        graph = LanGraph(lan, lan_graph(robots=robots, world="obs1", time_scale=2.0))
        with graph, DriverProcess(graph) as driver:
            driver.ready(timeout=90.0)
            for k in range(robots):
                lan.set_loss(robot_host(k), 0.10)
            trial = driver.trial(seed=3, wall_timeout=120.0, timeout=120.0)
            assert trial["completed"], trial
            fractions = sensing_fractions(trial, robots)
            assert all(f is not None and f >= 0.83 for f in fractions), (fractions, trial["status"])
            for k in range(robots):
                lan.set_loss(robot_host(k), 0.0)
            cut = link_cut(driver, lan, seed=4, robot=1, outage=1.5)
            assert cut["stop_s"] <= 0.5, cut
            assert cut["rejoin_s"] <= 5.0, cut
            assert lan.leaks() == 0
