"""The processes of a lab on a ``Lan``: workstation (discovery server, simulator, trial manager), one LD node per robot.

Every node finds the others through the Fast DDS discovery server in the workstation's namespace
(``ROS_DISCOVERY_SERVER``; the workstation's processes are super clients, the robots plain clients), over
UDPv4 only. The simulator runs in real time at ``time_scale`` simulated seconds per wall second; its
watchdog (``watchdog_timeout`` wall s) stands for the robot's own base stopping when its link is lost: the
LD node's zero command cannot cross a cut link, so the simulator's record of the wheels shows the stop.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from flock_bringup.discovery import DEFAULT_PORT, WRITER_HEARTBEAT_S, client_env, lossy_link_env, server_command
from flock_bringup.graph_config import manager_worlds, ros_args
from flock_testbeds.lan.netns import WS, Lan, robot_host

SERVER = "discovery_server"


@dataclass
class LanGraphConfig:
    """What runs on the LAN."""

    robots: int = 10
    world: str = "obs1"
    time_scale: float = 5.0
    dt: float = 0.1
    watchdog_timeout: float = 0.3  # wall s: the simulated base stops when its commands stop coming
    companion_wait: float = 0.03  # s: an LD node acts this long after a range_bearing at the latest
    max_sensing_age: float = 0.3  # s: an LD node stops its base when its sensing is older
    port: int = DEFAULT_PORT
    server_backup: bool = False  # fast-discovery-server -b (database in a file); restored, it was not found (2.14)
    writer_heartbeat: float = WRITER_HEARTBEAT_S  # s: reliable writers' heartbeat (flock_bringup.discovery; 0 = 3 s)
    log_dir: str = ""  # '' = a temporary folder


class LanGraph:
    """Start and stop the lab's processes on ``lan`` (a context manager; ``lan.close`` is the last resort)."""

    def __init__(self, lan: Lan, config: LanGraphConfig) -> None:
        self.lan = lan
        self.config = config
        self.server = f"{lan.ip(WS)}:{config.port}"
        self.processes: dict[str, subprocess.Popen] = {}
        self._tmp = None if config.log_dir else tempfile.TemporaryDirectory(prefix="flock-lan-")
        self.log_dir = Path(config.log_dir or self._tmp.name)  # type: ignore[union-attr]
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self._logs: list[IO[str]] = []

    def _start(self, name: str, host: str, argv: list[str], env: dict[str, str]) -> subprocess.Popen:
        """Start one process in ``host``'s namespace, in ``log_dir``, output to ``<log_dir>/<name>.log``."""
        log = open(self.log_dir / f"{name}.log", "a", encoding="utf-8")
        self._logs.append(log)
        env = dict(env, **lossy_link_env(self.config.writer_heartbeat))
        proc = self.lan.run(host, argv, env, stdout=log, stderr=subprocess.STDOUT, cwd=self.log_dir)
        self.processes[name] = proc
        return proc

    def workstation_env(self) -> dict[str, str]:
        """Environment of the workstation's ROS processes: super clients of the discovery server."""
        return client_env(server=self.server, super_client=True)

    def start_server(self) -> subprocess.Popen:
        """Start (or restart) the discovery server in the workstation's namespace (backup file in ``log_dir``)."""
        extra = ["-b"] if self.config.server_backup else []
        return self._start(SERVER, WS, [*server_command(self.lan.ip(WS), self.config.port), *extra], {})

    def start_workstation(self) -> None:
        """Start the discovery server, the simulator (real time) and the trial manager."""
        c = self.config
        self.start_server()
        common = {"use_sim_time": True, "world": c.world, "robots": c.robots, "dt": c.dt}
        sim = dict(common, mode="realtime", time_scale=c.time_scale, watchdog_timeout=c.watchdog_timeout)
        python = sys.executable
        self._start("swarm_sim", WS, [python, "-m", "swarm_sim.sim_node", *ros_args(sim)], self.workstation_env())
        manager = dict(common, **manager_worlds(c.world))  # a world file: its folder is the manager's worlds_dir
        self._start("trial_manager", WS, [python, "-m", "trial_manager.manager_node", *ros_args(manager)],
                    self.workstation_env())

    def robot_command(self, k: int) -> list[str]:
        """Return the command line of robot ``k``'s LD node (``flock robot``)."""
        c = self.config
        return [sys.executable, "-m", "flock_cli", "robot", "--id", str(k), "--discovery-server", self.server,
                "--companion-wait", str(c.companion_wait), "--max-sensing-age", str(c.max_sensing_age)]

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
