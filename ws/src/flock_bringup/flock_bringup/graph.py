"""Bring the simulated ROS 2 graph up as three supervised processes (and down again).

Process layout (Fast DDS makes one participant per process and strains past ~70 of them, so robots
share a process):
  1. ``swarm_sim``      the simulator node (physics backend + tracker emulation), SingleThreadedExecutor;
  2. ``trial_manager``  the trial manager node (task rules, scoring, recording), SingleThreadedExecutor;
  3. ``ld_node``        every robot's LD node (``/robot_<k>/ld_node``) in one executor (robots listed in
                        ``solo_robots`` get a process each).
Each process is started as ``python -m <module>`` with the caller's environment (so ``ROS_DOMAIN_ID`` and
``ROS_AUTOMATIC_DISCOVERY_RANGE`` apply) plus ``GraphConfig.env`` (discovery settings), and every node gets
``use_sim_time:=true``. ``flock lab`` adds a Fast DDS discovery server (process ``discovery_server``) and
leaves the LD nodes out (``include_ld``): they run on the robots. Processes that exit are restarted
(``flock_bringup.supervisor``).
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from flock_bringup.discovery import SERVER_RESTART_DELAY_S
from flock_bringup.graph_config import GraphConfig, manager_worlds, ros_args
from flock_bringup.lab_graph import lab_commands
from flock_bringup.supervisor import RestartPolicy, Supervisor
from flocking_ros.sensing_mode import continuous_floor
from flocking_ros.shm import ShmReport, clean_stale_shm


def graph_commands(config: GraphConfig) -> dict[str, list[str]]:
    """Return the command line of each process, by process name."""
    from flocking_core.world.layout import load_world

    robots = config.robots or load_world(config.world).robots
    python = sys.executable
    common = {"use_sim_time": not config.camera_source}  # a real camera: wall clock, nothing publishes /clock
    model = {"robot_model": config.robot_model} if config.robot_model != "moorebot" else {}
    sim = dict(common, **model, world=config.world, robots=robots, backend=config.backend, mode=config.mode,
               dt=config.dt, watchdog_timeout=config.watchdog_timeout, sensing=config.sensing, **config.extra_sim)
    if config.time_scale != 1.0:
        sim["time_scale"] = config.time_scale
    if continuous_floor(config.sensing, config.mode):  # ValueError for an unknown sensing mode
        sim.setdefault("clock_period", 0.0)  # /clock every cycle: the camera's frames fall on the cycles
    manager = dict(common, **model, **manager_worlds(config.world, config.worlds_dir), robots=robots, dt=config.dt,
                   record_dir=config.record_dir, reposition=config.reposition, **config.extra_manager)
    commands: dict[str, list[str]] = {}
    if config.discovery_server:
        from flock_bringup.discovery import parse_endpoint, server_command

        commands["discovery_server"] = server_command(*parse_endpoint(config.discovery_server))
    if config.camera_source:  # a real lab: the tracker on the camera, no simulator
        commands["trial_manager"] = [python, "-m", "trial_manager.manager_node", *ros_args(manager)]
    elif config.compose:
        commands["sim_manager"] = [python, "-m", "flock_bringup.graph", *ros_args(dict(sim, **manager))]
    else:
        commands.update({
            "swarm_sim": [python, "-m", "swarm_sim.sim_node", *ros_args(sim)],
            "trial_manager": [python, "-m", "trial_manager.manager_node", *ros_args(manager)],
        })
    commands.update(lab_commands(config, robots, sim))
    if not config.include_ld:
        return commands
    # On the terminal the simulated robots log warnings only (failures, stale sensing): their state
    # lines (sensing arrived, stopped on shutdown) come ten per trial. Log files keep everything.
    quiet = [] if config.log_dir else ["--log-level", "warn"]
    ld_params = dict(common, **ld_base(config.robot_model), **ld_timing(config))
    model_args = ["--robot-model", config.robot_model] if model else []
    shared = [k for k in range(robots) if k not in config.solo_robots]
    hosts = max(1, min(config.ld_processes, len(shared)))
    for h in range(hosts if shared else 0):
        ids = ",".join(map(str, shared[h::hosts]))
        commands["ld_nodes" if hosts == 1 else f"ld_nodes_{h}"] = [
            python, "-m", "ld_flocking.node", "--ids", ids, "--executor", config.executor, *model_args,
            *ros_args(ld_params), *quiet]
    for k in config.solo_robots:
        commands[f"ld_node_{k}"] = [python, "-m", "ld_flocking.node", "--robot", str(k), *model_args,
                                    *ros_args(ld_params), *quiet]
    return commands


def ld_timing(config: GraphConfig) -> dict[str, float]:
    """Return the LD nodes' timing parameters the graph sets (``companion_wait``, ``max_sensing_age``; s)."""
    timing = {"companion_wait": config.companion_wait, "max_sensing_age": config.max_sensing_age}
    return {name: value for name, value in timing.items() if value is not None}


def robot_command(config: GraphConfig, robot: int, server: str, sim_time: bool = False) -> list[str]:
    """Return robot ``robot``'s own process: ``flock robot``, a client of the discovery server ``server`` (IP:PORT).

    What a robot runs on its own host (the emulated LAN, a robot container): its LD node with the graph's
    timing parameters, on the wall clock unless ``sim_time`` (the simulator's /clock).
    """
    argv = [sys.executable, "-m", "flock_cli", "robot", "--id", str(robot), "--discovery-server", server]
    for name, value in ld_timing(config).items():
        argv += ["--" + name.replace("_", "-"), f"{value:g}"]
    return argv + (["--use-sim-time"] if sim_time else [])


def ld_base(robot_model: str) -> dict[str, str]:
    """Return the LD nodes' base in a simulated graph: a Scout model's robots drive cmd_vel Twist directly.

    (A real Scout is driven through its ROS 1 bridge, ``flock robot --base scout``; the simulator takes the
    Scout model's commands as Twist on cmd_vel, which is what a ``twist`` base sends.)
    """
    from flocking_core.ld.robot import load_robot

    return {"base": "twist"} if load_robot(robot_model).base == "scout" else {}


class Graph:
    """The running, supervised processes of one graph; a context manager (``with Graph(config) as graph:``).

    A process that exits on its own is restarted with back-off (``flock_bringup.supervisor``); ``kill`` kills one
    (restarted too unless told otherwise); ``stop`` ends them all. Start it from the thread that lives as
    long as the graph (the main thread): children get SIGTERM when the thread that started them ends.
    """

    def __init__(self, config: GraphConfig, policy: RestartPolicy | None = None) -> None:
        self.config = config
        self.supervisor = Supervisor(policy)
        self.shm_report: ShmReport | None = None  # what ``start`` cleaned from /dev/shm

    @property
    def processes(self) -> dict[str, subprocess.Popen]:
        """The current process of each name (a restart replaces it)."""
        return {name: child.proc for name, child in self.supervisor.children.items() if child.proc is not None}

    def start(self) -> Graph:
        """Start every process (stdout and stderr to ``config.log_dir``/<name>.log if set); return self.

        Stale Fast DDS shared-memory files (``flocking_ros.shm``: killed processes' leftovers) go first.
        """
        self.shm_report = clean_stale_shm()
        base = dict(os.environ)
        nodes_env = dict(base, **self.config.env)
        ld_env = nodes_env if self.config.ld_env is None else dict(base, **self.config.ld_env)
        for name, command in graph_commands(self.config).items():
            env = ld_env if name.startswith("ld_node") else nodes_env
            env = server_env(base) if name == "discovery_server" else env
            log = str(Path(self.config.log_dir) / f"{name}.log") if self.config.log_dir else ""
            self.supervisor.add(name, command, env, log, SERVER_RESTART_DELAY_S if name == "discovery_server" else 0.0)
        return self

    def failed(self) -> list[str]:
        """Names of the processes not running now (awaiting a restart, given up, or killed for good)."""
        return self.supervisor.failed()

    def given_up(self) -> list[str]:
        """Names of the processes that kept failing at start-up and are no longer restarted."""
        return self.supervisor.given_up()

    def restarts(self, name: str) -> int:
        """How many times the process ``name`` was restarted."""
        return self.supervisor.children[name].restarts

    def kill(self, name: str, restart: bool = True) -> None:
        """Kill one process at once (SIGKILL), e.g. the LD nodes' host; supervision restarts it unless told not to."""
        self.supervisor.kill(name, restart)

    def resume(self, name: str) -> None:
        """Start ``name`` again now (after ``kill(name, restart=False)`` or giving up) and supervise it again."""
        self.supervisor.resume(name)

    def stop(self, timeout: float = 10.0) -> None:
        """Stop supervising; SIGINT every process, then SIGKILL what is left after ``timeout`` s."""
        self.supervisor.stop(timeout)

    def __enter__(self) -> Graph:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def server_env(env: dict[str, str]) -> dict[str, str]:
    """Return the environment of the discovery server: ``env`` without the client settings."""
    return {k: v for k, v in env.items() if k not in ("ROS_DISCOVERY_SERVER", "ROS_SUPER_CLIENT", "ROS_STATIC_PEERS")}


def main_composed(args: list[str] | None = None) -> int:
    """Run the simulator and the trial manager in one process and one executor (``GraphConfig.compose``)."""
    import rclpy

    from flocking_ros.security import refuse_security
    from flocking_ros.spin import spin_nodes
    from swarm_sim.sim_node import SimNode
    from trial_manager.manager_node import TrialManager

    refuse_security("sim_manager")
    rclpy.init(args=args)
    return spin_nodes([SimNode(), TrialManager()])


if __name__ == "__main__":
    sys.exit(main_composed())
