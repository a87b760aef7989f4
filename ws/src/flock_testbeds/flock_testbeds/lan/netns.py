"""``Lan``: a workstation and N robot hosts as network namespaces on a private Linux bridge.

    with Lan(robots=3) as lan:                  # root and ``ip netns`` needed; see ``unavailable()``
        server = lan.run("ws", ["python", "-m", ...])
        lan.set_loss("r0", 0.1)                 # 10 % random drop each way on robot 0's link
        lan.cut("r1"); lan.restore("r1")        # link outage (the robot's bridge port down, then up)

Layout: one bridge ``<name>b`` with no address (the host takes no part in the LAN); per host a
namespace ``<name>-<host>`` ("ws", "r0", "r1", ...) with ``lo`` up and ``eth0``, the peer of the veth
``<name><tag>`` on the bridge, addressed on ``subnet`` (ws = first host address, robot k = the
(k+2)-th), a multicast route on ``eth0`` and no default route: nothing can reach an address outside
the subnet. A "fence" chain in each namespace drops and counts any packet sent on ``eth0`` to an
address outside the subnet and the multicast range (``leaks``). Loss is iptables' ``statistic``
match (this kernel has no netem) on INPUT and/or OUTPUT of ``eth0`` inside the robot's namespace.
With bridge netfilter active (dockerd sets FORWARD to DROP) one FORWARD accept rule for the bridge
is added in the host's filter table. ``close`` (also on exceptions) kills what still runs in the
namespaces and removes everything this object created, and only that.
"""
from __future__ import annotations

import ipaddress
import os
import secrets
import shutil
import signal
import subprocess
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

from flock_testbeds.lan.cleanup import MARKERS, sh, sweep

WS = "ws"
FENCE = "LDFENCE"
MULTICAST = "224.0.0.0/4"
BRIDGE_NF = Path("/proc/sys/net/bridge/bridge-nf-call-iptables")
LAN_ENV = {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
DIRECTIONS = ("both", "in", "out")


def unavailable() -> str:
    """Why a ``Lan`` cannot be built here ('' when it can): root, ``ip netns`` and ``iptables`` are needed."""
    if os.geteuid() != 0:
        return "not root (network namespaces need root)"
    if not shutil.which("ip"):
        return "no 'ip' command (Debian: apt-get install iproute2; scripts/setup.sh does it as root)"
    probe = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    if probe.returncode != 0:
        return f"'ip netns' does not work here: {probe.stderr.strip()}"
    if not shutil.which("iptables"):
        return "no 'iptables' command (Debian: apt-get install iptables; scripts/setup.sh does it as root)"
    return ""


def robot_host(k: int) -> str:
    """Return the host name of robot ``k`` in a ``Lan`` ("r<k>")."""
    return f"r{k}"


class Lan:
    """The LAN of one workstation ("ws") and ``robots`` robot hosts ("r0".."r<n-1>"); a context manager."""

    def __init__(self, robots: int, subnet: str = "", name: str = "", multicast: bool = True) -> None:
        self.name = name or f"ld{secrets.token_hex(3)[:5]}"
        if len(self.name) > 8 or not self.name.isalnum():
            raise ValueError(f"LAN name '{self.name}': at most 8 letters and digits (interface names)")
        self.subnet = ipaddress.ip_network(subnet or f"10.213.{os.getpid() % 250}.0/24")
        if not self.subnet.is_private:
            raise ValueError(f"subnet {self.subnet} is not a private network")
        hosts = list(self.subnet.hosts())
        if robots < 1 or robots + 1 > len(hosts):
            raise ValueError(f"{robots} robots do not fit in {self.subnet}")
        self.hosts = [WS] + [robot_host(k) for k in range(robots)]
        self.addresses = {host: str(hosts[i]) for i, host in enumerate(self.hosts)}
        self.multicast = multicast
        self.bridge = f"{self.name}b"
        self.processes: list[subprocess.Popen] = []
        self._made_ns: list[str] = []
        self._made_links: list[str] = []
        self._forward_rule: list[str] = []
        self._loss: dict[str, list[list[str]]] = {}

    # ------------------------------------------------------------------ names
    def netns(self, host: str) -> str:
        """Return the namespace name of ``host``."""
        if host not in self.addresses:
            raise KeyError(f"no host '{host}' in this LAN (hosts: {', '.join(self.hosts)})")
        return f"{self.name}-{host}"

    def link(self, host: str) -> str:
        """Return the bridge-side veth of ``host`` (in the host's root namespace)."""
        self.netns(host)
        return f"{self.name}{'w' if host == WS else host[1:]}"

    def ip(self, host: str) -> str:
        """Return the address of ``host`` on the subnet."""
        self.netns(host)
        return self.addresses[host]

    # ------------------------------------------------------------------ building and removing
    def start(self) -> Lan:
        """Create the bridge, the namespaces and their links; on any failure remove what was made and raise."""
        sweep()
        MARKERS.mkdir(parents=True, exist_ok=True)
        (MARKERS / f"{self.name}.pid").write_text(str(os.getpid()))
        try:
            sh("ip", "link", "add", self.bridge, "type", "bridge", "forward_delay", "0", "mcast_snooping", "0")
            self._made_links.append(self.bridge)
            _no_ipv6(self.bridge)
            sh("ip", "link", "set", self.bridge, "up")
            for host in self.hosts:
                self._add_host(host)
            if BRIDGE_NF.exists() and BRIDGE_NF.read_text().strip() == "1" and shutil.which("iptables"):
                rule = ["FORWARD", "-i", self.bridge, "-o", self.bridge, "-j", "ACCEPT"]
                sh("iptables", "-w", "-I", *rule)
                self._forward_rule = rule
        except BaseException:
            self.close()
            raise
        return self

    def _add_host(self, host: str) -> None:
        """Add ``host``'s namespace, veth pair (``eth0`` inside), address, routes and fence."""
        ns, link = self.netns(host), self.link(host)
        sh("ip", "netns", "add", ns)
        self._made_ns.append(ns)
        sh("ip", "netns", "exec", ns, "sysctl", "-qw", "net.ipv6.conf.all.disable_ipv6=1",
            "net.ipv6.conf.default.disable_ipv6=1")
        sh("ip", "-n", ns, "link", "set", "lo", "up")
        sh("ip", "link", "add", link, "type", "veth", "peer", "name", "eth0", "netns", ns)
        self._made_links.append(link)
        _no_ipv6(link)
        sh("ip", "link", "set", link, "master", self.bridge, "up")
        sh("ip", "-n", ns, "addr", "add", f"{self.addresses[host]}/{self.subnet.prefixlen}", "dev", "eth0")
        sh("ip", "-n", ns, "link", "set", "eth0", "up")
        if self.multicast:
            sh("ip", "-n", ns, "route", "add", MULTICAST, "dev", "eth0")
        if shutil.which("iptables"):
            ipt = ["ip", "netns", "exec", ns, "iptables", "-w"]
            sh(*ipt, "-N", FENCE)
            sh(*ipt, "-A", FENCE, "-d", str(self.subnet), "-j", "RETURN")
            sh(*ipt, "-A", FENCE, "-d", MULTICAST, "-j", "RETURN")
            sh(*ipt, "-A", FENCE, "-j", "DROP")
            sh(*ipt, "-A", "OUTPUT", "-o", "eth0", "-j", FENCE)

    def stop_processes(self, timeout: float = 5.0) -> None:
        """SIGTERM every process started with ``run`` (its process group), SIGKILL what is left after ``timeout``."""
        for proc in self.processes:
            if proc.poll() is None:
                _signal_group(proc, signal.SIGTERM)
        deadline = time.monotonic() + timeout
        for proc in self.processes:
            try:
                proc.wait(timeout=max(0.05, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal_group(proc, signal.SIGKILL)
                proc.wait(timeout=5)

    def close(self) -> None:
        """Kill what still runs in the namespaces, then remove the rule, links, bridge and namespaces made."""
        self.stop_processes()
        for ns in self._made_ns:
            for pid in sh("ip", "netns", "pids", ns, check=False).stdout.split():
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except (ProcessLookupError, ValueError):
                    pass
        if self._forward_rule:
            sh("iptables", "-w", "-D", *self._forward_rule, check=False)
            self._forward_rule = []
        for link in reversed(self._made_links):
            sh("ip", "link", "del", link, check=False)
        for ns in self._made_ns:
            sh("ip", "netns", "del", ns, check=False)
        self._made_links, self._made_ns, self._loss = [], [], {}
        (MARKERS / f"{self.name}.pid").unlink(missing_ok=True)

    def __enter__(self) -> Lan:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ using it
    def env(self, extra: Mapping[str, str | None] | None = None) -> dict[str, str]:
        """Return the environment of a process in the LAN: ours, UDPv4 only, discovery range SUBNET, then ``extra``."""
        env = dict(os.environ, **LAN_ENV)
        env.pop("ROS_LOCALHOST_ONLY", None)
        for key, value in (extra or {}).items():
            if value is None:
                env.pop(key, None)
            else:
                env[key] = value
        return env

    def run(self, host: str, argv: Sequence[str], env: Mapping[str, str | None] | None = None,
            **popen: Any) -> subprocess.Popen:
        """Start ``argv`` in ``host``'s namespace (``ip netns exec``, own process group); ``close`` stops it."""
        popen.setdefault("stdin", subprocess.DEVNULL)
        proc = subprocess.Popen(["ip", "netns", "exec", self.netns(host), *argv], env=self.env(env),
                                start_new_session=True, **popen)
        self.processes.append(proc)
        return proc

    def exec(self, host: str, *argv: str, check: bool = True) -> subprocess.CompletedProcess:
        """Run a short command in ``host``'s namespace and return its completed process."""
        return sh("ip", "netns", "exec", self.netns(host), *argv, check=check)

    def set_loss(self, host: str, probability: float, direction: str = "both") -> None:
        """Drop packets on ``host``'s ``eth0`` at random with ``probability``, arriving (in), leaving (out) or both."""
        if not 0.0 <= probability <= 1.0:
            raise ValueError(f"loss probability {probability} is outside 0..1")
        if direction not in DIRECTIONS:
            raise ValueError(f"direction '{direction}': one of {', '.join(DIRECTIONS)}")
        ipt = ["iptables", "-w"]
        for rule in self._loss.pop(host, []):
            self.exec(host, *ipt, "-D", *rule)
        rules = []
        if probability > 0.0:
            match = ["-m", "statistic", "--mode", "random", "--probability", f"{probability:.6f}", "-j", "DROP"]
            if direction in ("both", "in"):
                rules.append(["INPUT", "-i", "eth0", *match])
            if direction in ("both", "out"):
                rules.append(["OUTPUT", "-o", "eth0", *match])
        for rule in rules:
            self.exec(host, *ipt, "-A", *rule)
        self._loss[host] = rules

    def loss_rules(self, host: str) -> list[str]:
        """Return the iptables rules in ``host``'s namespace that drop at random (``iptables -S`` lines)."""
        listed = self.exec(host, "iptables", "-w", "-S").stdout.splitlines()
        return [line for line in listed if "statistic" in line]

    def cut(self, host: str) -> None:
        """Take ``host``'s link down (its bridge port), as a robot out of radio range."""
        sh("ip", "link", "set", self.link(host), "down")

    def restore(self, host: str) -> None:
        """Bring ``host``'s link back up."""
        sh("ip", "link", "set", self.link(host), "up")

    def leaks(self) -> int:
        """Packets the fences dropped: sent on a LAN link to an address outside the subnet and multicast."""
        total = 0
        for host in self.hosts:
            listed = self.exec(host, "iptables", "-w", "-L", FENCE, "-v", "-x", "-n").stdout.splitlines()
            total += sum(int(line.split()[0]) for line in listed[2:] if line.split()[2:3] == ["DROP"])
        return total

    def routes(self, host: str) -> list[str]:
        """``ip route`` of ``host``'s namespace (every table), one line each."""
        return self.exec(host, "ip", "route", "show", "table", "all").stdout.splitlines()


def _no_ipv6(ifname: str) -> None:
    """Switch IPv6 off on one of our interfaces in the root namespace (no link-local address on the LAN)."""
    knob = Path(f"/proc/sys/net/ipv6/conf/{ifname}/disable_ipv6")
    if knob.exists():
        knob.write_text("1")


def _signal_group(proc: subprocess.Popen, signum: int) -> None:
    """Send ``signum`` to the process group of ``proc`` (made by ``start_new_session``), if it still exists."""
    try:
        os.killpg(proc.pid, signum)
    except ProcessLookupError:
        pass
