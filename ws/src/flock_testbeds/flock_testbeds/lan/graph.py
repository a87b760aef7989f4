"""The processes of a lab on a ``Lan``: workstation (discovery server, simulator, trial manager), one LD node per robot.

The graph is a ``GraphConfig`` (``lan_graph``: the LAN's defaults) and its command lines come from
``flock_bringup.graph``, as for ``flock up``; ``LanNet`` holds what only the LAN has.

Every node finds the others through the Fast DDS discovery server in the workstation's namespace
(``ROS_DISCOVERY_SERVER``; the workstation's processes are super clients, the robots plain clients), over
UDPv4 only. The simulator runs in real time at ``time_scale`` simulated seconds per wall second; its
watchdog (``watchdog_timeout`` wall s) stands for the robot's own base stopping when its link is lost: the
LD node's zero command cannot cross a cut link, so the simulator's record of the wheels shows the stop.
"""
from __future__ import annotations

import subprocess
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO, Any

from flock_bringup.discovery import DEFAULT_PORT, WRITER_HEARTBEAT_S, client_env, lossy_link_env, server_command
from flock_bringup.graph import graph_commands, robot_command
from flock_bringup.graph_config import GraphConfig
from flock_testbeds.lan.netns import WS, Lan, robot_host

SERVER = "discovery_server"


# The LAN's graph unless told otherwise: the lab's processes in real time at 5x, watchdog and sensing age for a
# lossy link, every LD node on its robot's host (``robot_command``), not in the graph's own processes.
LAN_DEFAULTS: dict[str, Any] = {
    "robots": 10, "world": "obs1", "mode": "realtime", "time_scale": 5.0,
    "watchdog_timeout": 0.3,  # wall s: the simulated base stops when its commands stop coming
    "companion_wait": 0.03,  # s: an LD node acts this long after a range_bearing at the latest
    "max_sensing_age": 0.3,  # s: an LD node stops its base when its sensing is older
    "include_ld": False,
}


def lan_graph(**fields: Any) -> GraphConfig:
    """Return the ``GraphConfig`` of a LAN: ``LAN_DEFAULTS`` with ``fields`` (any ``GraphConfig`` field) over them."""
    return GraphConfig(**dict(LAN_DEFAULTS, **fields))


@dataclass
class LanNet:
    """What the LAN adds to its graph: the discovery server's port and backup, the reliable writers' heartbeat."""

    port: int = DEFAULT_PORT
    server_backup: bool = False  # fast-discovery-server -b (database in a file); restored, it was not found (2.14)
    writer_heartbeat: float = WRITER_HEARTBEAT_S  # s: reliable writers' heartbeat (flock_bringup.discovery; 0 = 3 s)


class LanGraph:
    """Start and stop the lab's processes on ``lan`` (a context manager; ``lan.close`` is the last resort)."""

    def __init__(self, lan: Lan, config: GraphConfig, net: LanNet | None = None) -> None:
        self.lan = lan
        self.config = config
        self.net = net or LanNet()
        self.server = f"{lan.ip(WS)}:{self.net.port}"
        self.processes: dict[str, subprocess.Popen] = {}
        self._tmp = None if config.log_dir else tempfile.TemporaryDirectory(prefix="flock-lan-")
        self.log_dir = Path(config.log_dir or self._tmp.name)  # type: ignore[union-attr]
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self._logs: list[IO[str]] = []

    def _start(self, name: str, host: str, argv: list[str], env: dict[str, str]) -> subprocess.Popen:
        """Start one process in ``host``'s namespace, in ``log_dir``, output to ``<log_dir>/<name>.log``."""
        log = open(self.log_dir / f"{name}.log", "a", encoding="utf-8")
        self._logs.append(log)
        env = dict(env, **lossy_link_env(self.net.writer_heartbeat))
        proc = self.lan.run(host, argv, env, stdout=log, stderr=subprocess.STDOUT, cwd=self.log_dir)
        self.processes[name] = proc
        return proc

    def workstation_env(self) -> dict[str, str]:
        """Environment of the workstation's ROS processes: super clients of the discovery server."""
        return client_env(server=self.server, super_client=True)

    def start_server(self) -> subprocess.Popen:
        """Start (or restart) the discovery server in the workstation's namespace (backup file in ``log_dir``)."""
        extra = ["-b"] if self.net.server_backup else []
        return self._start(SERVER, WS, [*server_command(self.lan.ip(WS), self.net.port), *extra], {})

    def start_workstation(self) -> None:
        """Start the discovery server, then the graph's workstation processes (``graph_commands``)."""
        self.start_server()
        for name, argv in graph_commands(replace(self.config, include_ld=False, discovery_server="")).items():
            self._start(name, WS, argv, self.workstation_env())

    def robot_command(self, k: int) -> list[str]:
        """Return the command line of robot ``k``'s LD node (``flock robot``, ``flock_bringup.graph.robot_command``)."""
        return robot_command(self.config, k, self.server)

    def start_robot(self, k: int) -> subprocess.Popen:
        """Start (or restart) robot ``k``'s LD node in its namespace, a plain client of the discovery server."""
        return self._start(f"ld_node_{k}", robot_host(k), self.robot_command(k), client_env(server=self.server))

    def start(self) -> LanGraph:
        """Start the workstation's processes and every robot's LD node; return self."""
        self.start_workstation()
        for k in range(self.config.robots):
            self.start_robot(k)
        return self

    def stop_one(self, name: str, timeout: float = 5.0) -> None:
        """SIGTERM one process (SIGKILL after ``timeout``) and wait for it."""
        proc = self.processes.pop(name, None)
        if proc is None or proc.poll() is not None:
            return
        proc.terminate()
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)

    def kill(self, name: str) -> None:
        """SIGKILL one process at once (a crash) and wait for it."""
        proc = self.processes.pop(name, None)
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)

    def exited(self) -> list[str]:
        """Names of the processes that have exited."""
        return [name for name, proc in self.processes.items() if proc.poll() is not None]

    def tail(self, name: str, lines: int = 15) -> str:
        """Return the last ``lines`` lines of process ``name``'s log."""
        path = self.log_dir / f"{name}.log"
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:]) if path.exists() else ""

    def stop(self) -> None:
        """Stop every process (SIGTERM, then SIGKILL) and close the logs."""
        for name in list(self.processes):
            self.stop_one(name)
        for log in self._logs:
            log.close()
        self._logs = []
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> LanGraph:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
