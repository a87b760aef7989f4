"""Bring the simulated ROS 2 graph up as three processes (and down again).

Process layout (Fast DDS makes one participant per process and strains past ~70 of them, so robots
share a process):
  1. ``swarm_sim``      the simulator node (physics backend + tracker emulation), SingleThreadedExecutor;
  2. ``trial_manager``  the trial manager node (task rules, scoring, recording), SingleThreadedExecutor;
  3. ``ld_node``        every robot's LD node (``/robot_<k>/ld_node``) in one executor (robots listed in
                        ``solo_robots`` get a process each).
Each process is started as ``python -m <module>`` with the same environment (so ``ROS_DOMAIN_ID`` and
``ROS_AUTOMATIC_DISCOVERY_RANGE`` of the caller apply) and every node gets ``use_sim_time:=true``.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any


@dataclass
class GraphConfig:
    """What ``flock up`` starts. robots 0 = the world's own count."""

    robots: int = 0
    world: str = "obs1"
    backend: str = "batch"
    mode: str = "lockstep"
    dt: float = 0.1
    watchdog_timeout: float = 2.0
    record_dir: str = ""
    executor: str = "single"  # the LD host's executor: single (rclpy) or events (experimental C++)
    extra_sim: dict[str, Any] = field(default_factory=dict)  # more ROS parameters of the simulator node
    ld_processes: int = 1  # processes sharing the LD nodes (robots dealt round-robin)
    solo_robots: tuple[int, ...] = ()  # robots whose LD node runs in a process of its own (e.g. to kill it)
    compose: bool = False  # simulator and trial manager in one process (one executor)
    log_dir: str = ""  # where each process's stdout/stderr go ('' = inherit)


def _ros_args(params: dict[str, Any]) -> list[str]:
    """Turn ROS parameters into ``--ros-args -p name:=value ...`` (booleans as true/false, '' for an empty string)."""
    out = ["--ros-args"]
    for name, value in params.items():
        if isinstance(value, bool):
            value = "true" if value else "false"
        elif isinstance(value, str):
            value = value if value else "''"
        out += ["-p", f"{name}:={value}"]
    return out


def graph_commands(config: GraphConfig) -> dict[str, list[str]]:
    """Return the command line of each process, by process name."""
    from flocking_core.world.layout import load_world

    robots = config.robots or load_world(config.world).robots
    python = sys.executable
    common = {"use_sim_time": True}
    sim = dict(common, world=config.world, robots=robots, backend=config.backend, mode=config.mode, dt=config.dt,
               watchdog_timeout=config.watchdog_timeout, **config.extra_sim)
    manager = dict(common, world=config.world, robots=robots, dt=config.dt, record_dir=config.record_dir)
    if config.compose:
        commands = {"sim_manager": [python, "-m", "flock_cli.graph", *_ros_args(dict(sim, **manager))]}
    else:
        commands = {
            "swarm_sim": [python, "-m", "swarm_sim.sim_node", *_ros_args(sim)],
            "trial_manager": [python, "-m", "trial_manager.manager_node", *_ros_args(manager)],
        }
    shared = [k for k in range(robots) if k not in config.solo_robots]
    hosts = max(1, min(config.ld_processes, len(shared)))
    for h in range(hosts if shared else 0):
        ids = ",".join(map(str, shared[h::hosts]))
        commands["ld_nodes" if hosts == 1 else f"ld_nodes_{h}"] = [
            python, "-m", "ld_flocking.node", "--ids", ids, "--executor", config.executor, *_ros_args(common)]
    for k in config.solo_robots:
        commands[f"ld_node_{k}"] = [python, "-m", "ld_flocking.node", "--robot", str(k), *_ros_args(common)]
    return commands


class Graph:
    """The running processes of one graph; a context manager (``with Graph(config) as graph:``)."""

    def __init__(self, config: GraphConfig) -> None:
        self.config = config
        self.processes: dict[str, subprocess.Popen] = {}
        self._logs: list[IO[str]] = []

    def start(self) -> Graph:
        """Start every process (stdout and stderr to ``config.log_dir``/<name>.log if set); return self."""
        for name, command in graph_commands(self.config).items():
            out = None
            if self.config.log_dir:
                Path(self.config.log_dir).mkdir(parents=True, exist_ok=True)
                out = open(Path(self.config.log_dir) / f"{name}.log", "w", encoding="utf-8")
                self._logs.append(out)
            self.processes[name] = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=out,
                                                    stderr=subprocess.STDOUT if out else None,
                                                    start_new_session=True)
        return self

    def failed(self) -> list[str]:
        """Names of the processes that have exited."""
        return [name for name, proc in self.processes.items() if proc.poll() is not None]

    def kill(self, name: str) -> None:
        """Kill one process at once (SIGKILL), e.g. the LD nodes' host to test the watchdog."""
        proc = self.processes[name]
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)

    def stop(self, timeout: float = 10.0) -> None:
        """SIGINT every process, then SIGKILL what is left after ``timeout`` s."""
        for proc in self.processes.values():
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout
        for proc in self.processes.values():
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
        for log in self._logs:
            log.close()
        self._logs = []

    def __enter__(self) -> Graph:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def main_composed(args: list[str] | None = None) -> int:
    """Run the simulator and the trial manager in one process and one executor (``GraphConfig.compose``)."""
    import rclpy

    from flocking_ros.spin import spin_nodes
    from swarm_sim.sim_node import SimNode
    from trial_manager.manager_node import TrialManager

    rclpy.init(args=args)
    return spin_nodes([SimNode(), TrialManager()])


if __name__ == "__main__":
    sys.exit(main_composed())
