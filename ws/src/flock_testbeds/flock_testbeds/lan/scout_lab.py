"""The whole Scout loop on one machine: emulated Scouts on their own hosts, the lab's workstation driving them.

    with Lan(robots=3) as lan, ScoutLab(lan, scout_lab_graph("scout", robots=3), ScoutSetup("scout")) as lab:
        trials = run_trials(lab, seeds=[1])         # the "trial" events of flock_testbeds.lan.driver

In one ``Lan``: every robot host ``r<k>`` is a Scout (``base`` = ``scout``): Debian's rosmaster on port
``ros1_port`` and the Scout motor emulator (``swarm_sim.scout_emulator``, ROS 1), whose motors' motion goes
by UDP to the floor link on the workstation. The workstation ``ws`` runs what ``flock lab --sensing
tracker`` runs (``flock_bringup.graph.graph_commands`` of the same ``GraphConfig``: discovery server, the
simulator in real time at ``time_scale``, the synthetic overhead camera, the tracker, the trial manager),
the floor link ``scout_floor`` (the emulators' motion -> ``/robot_<k>/cmd_vel`` for the simulator, the front
ToF range back) and, as in the paper's lab (control on the workstation, sensing from the camera), one
``flock robot --id K --base scout --ros1-master http://<r<k>>:11311`` per robot, each with its ROS 1 bridge.
The comparison runs the same processes with ``base`` = ``wheels`` (the Scout's geometry and limits on a
``wheels`` base, ``scout_on_wheels()``: ``flock robot --base wheels``, the simulator takes ``cmd_wheels``; the
robot hosts stay empty: the same trial without ROS 1), ``twist`` (the Scout model driven over ``cmd_vel``
directly) or ``moorebot`` (the paper's robot on wheels: another robot, for scale).
Trials are run by ``flock_testbeds.lan.driver`` in the workstation's namespace (``DriverProcess``).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Iterable

from flock_bringup.graph_config import GraphConfig
from flock_testbeds.lan import scout
from flock_testbeds.lan.control import DriverProcess
from flock_testbeds.lan.graph import LanGraph, lan_graph
from flock_testbeds.lan.netns import WS, Lan, robot_host
from flocking_ros.sensing_mode import Sensing


def scout_on_wheels() -> str:
    """Return the path of a robot YAML that is ``moorebot_scout`` with ``base: wheels`` (written once, in /tmp)."""
    import tempfile

    from flocking_core.checks import package_dir

    text = (package_dir("flocking_core.ld", "robots") / "moorebot_scout.yaml").read_text()
    path = Path(tempfile.gettempdir()) / "flock_moorebot_scout_on_wheels.yaml"
    wanted = text.replace("\nname: moorebot_scout\n", "\nname: moorebot_scout_on_wheels\n").replace(
        "\nbase: scout\n", "\nbase: wheels\n")
    if not path.exists() or path.read_text() != wanted:
        path.write_text(wanted)
    return str(path)


BASE_MODELS = {"scout": "moorebot_scout", "twist": "moorebot_scout", "wheels": "scout_on_wheels",
               "moorebot": "moorebot"}
BASE_OF = {"scout": "scout", "twist": "twist", "wheels": "wheels", "moorebot": "wheels"}  # flock robot --base
FLOOR_PORT = 11911  # UDP port of the floor link on the workstation
STALL_TIMEOUT = 5.0  # s: flock lab's default --stall-timeout (a robot the poses show still fails, cause stalled)


@dataclass
class ScoutSetup:
    """What the Scout testbed adds to its LAN graph: the robots' base, the Scouts' topic, the floor link's port."""

    base: str = "scout"  # scout (emulated Scouts), wheels or twist (the Scout model), moorebot (see module doc)
    scout_topic: str = "cmd_vel"  # the Scouts' topic: cmd_vel (through the ToF limiter) or cmd_vel_force
    floor_port: int = FLOOR_PORT

    def check(self) -> None:
        """Raise ValueError naming a base that is not known."""
        if self.base not in BASE_MODELS:
            raise ValueError(f"base '{self.base}': one of {', '.join(BASE_MODELS)}")


def scout_lab_graph(base: str, **fields: Any) -> GraphConfig:
    """Return the Scout testbed's graph: the LAN's (``lan_graph``) with ``fields`` over these.

    The lab's real time, tracker sensing, the base's robot model (``BASE_MODELS``), ``flock lab``'s stall rule.
    """
    ScoutSetup(base).check()
    model = BASE_MODELS[base]
    defaults: dict[str, Any] = {"time_scale": 1.0, "sensing": Sensing.TRACKER.value,
                                "robot_model": scout_on_wheels() if model == "scout_on_wheels" else model,
                                "extra_manager": {"stall_timeout": STALL_TIMEOUT}}
    return lan_graph(**dict(defaults, **fields))


class ScoutLab(LanGraph):
    """The lab's workstation, its ``flock robot`` processes and the emulated Scouts on ``lan``."""

    def __init__(self, lan: Lan, config: GraphConfig, setup: ScoutSetup | None = None) -> None:
        self.setup = setup or ScoutSetup()
        self.setup.check()
        if os.path.splitext(config.world)[1] in (".yaml", ".yml"):
            config = replace(config, world=os.path.abspath(config.world))  # the processes run in the log folder
        super().__init__(lan, config)
        self.scouts = ScoutHosts(lan, self.log_dir) if self.setup.base == "scout" else None

    def start_workstation(self) -> None:
        """Start what ``flock lab --sensing tracker`` starts in the workstation's namespace, and the floor link."""
        super().start_workstation()
        if self.setup.base == "scout":
            self._start("scout_floor", WS, self.floor_command(), self.workstation_env())

    def floor_command(self) -> list[str]:
        """Return the floor link's command line (listening on the workstation's address)."""
        from flock_bringup.graph_config import ros_args

        c = self.config
        params = {"listen": self.floor(), "robots": c.robots, "world": c.world, "robot_model": c.robot_model}
        return [sys.executable, "-m", "swarm_sim.scout_floor", *ros_args(params)]

    def floor(self) -> str:
        """Return the floor link's UDP HOST:PORT (on the workstation)."""
        return f"{self.lan.ip(WS)}:{self.setup.floor_port}"

    def robot_command(self, k: int) -> list[str]:
        """Return robot ``k``'s ``flock robot`` command line (it runs on the workstation)."""
        argv = [*super().robot_command(k), "--robot-model", self.config.robot_model, "--base", BASE_OF[self.setup.base]]
        if self.setup.base == "scout":
            argv += ["--ros1-master", scout.master_uri(self.lan.ip(robot_host(k))), "--scout-topic",
                     self.setup.scout_topic]
        return argv

    def start_robot(self, k: int) -> subprocess.Popen:
        """Start robot ``k``'s LD node on the workstation (``flock robot``)."""
        return self._start(f"ld_node_{k}", WS, self.robot_command(k), self.workstation_env())

    def start(self) -> ScoutLab:
        """Start the workstation's processes, every Scout (in parallel; each waited for), then the LD nodes."""
        self.start_workstation()
        if self.scouts is not None:
            self.scouts.start_all(range(self.config.robots), self.floor())
        for k in range(self.config.robots):
            self.start_robot(k)
        return self

    def stop(self) -> None:
        """Stop the LD nodes (each bridge sends its Scout zero), then the Scouts, then the workstation."""
        for k in range(self.config.robots):
            self.stop_one(f"ld_node_{k}")
        if self.scouts is not None:
            self.scouts.stop()
        super().stop()


class ScoutHosts:
    """The emulated Scouts: per robot ``k`` a rosmaster and the motor emulator on host ``r<k>`` (``lan.scout``)."""

    def __init__(self, lan: Lan, log_dir: Path) -> None:
        self.lan, self.log_dir = lan, log_dir
        self.masters: dict[int, subprocess.Popen] = {}
        self.emulators: dict[int, scout.Emulator] = {}

    def start_one(self, k: int, floor: str) -> None:
        """Start robot ``k``'s master and emulator (its motion to the floor link at ``floor``); wait for both."""
        host = robot_host(k)
        self.masters[k] = scout.start_master(self.lan, host, self.log_dir, timeout=60.0)
        self.emulators[k] = scout.start_emulator(self.lan, host, k, self.log_dir, "--floor", floor, timeout=60.0)

    def start_all(self, robots: Iterable[int], floor: str) -> None:
        """Start the Scouts of ``robots`` side by side; raise the first start-up error."""
        ids = list(robots)
        with ThreadPoolExecutor(max_workers=max(1, min(8, len(ids)))) as pool:
            for done in [pool.submit(self.start_one, k, floor) for k in ids]:
                done.result()

    def wait_linked(self, robots: Iterable[int], topic: str, timeout: float) -> None:
        """Wait until every Scout's emulator has had a command from its bridge on ``topic`` (Ros1Error if not)."""
        deadline = time.monotonic() + timeout
        for k in robots:
            self.emulators[k].wait(lambda e: e["event"] == "cmd" and e.get("topic") == f"/{topic}",
                                   max(0.1, deadline - time.monotonic()), what=f"command on /{topic} (robot {k})")

    def summary(self, after: float) -> dict[str, Any]:
        """Sum over the Scouts of their events since ``after``: commands taken, motor changes by cause."""
        out = {"cmd": 0, "command": 0, "tof": 0, "deadman": 0}
        for emulator in self.emulators.values():
            out["cmd"] += len(emulator.since(after, "cmd"))
            for event in emulator.since(after, "motor"):
                out[str(event.get("why"))] = out.get(str(event.get("why")), 0) + 1
        return out

    def stop(self) -> None:
        """SIGTERM the emulators, then the masters (SIGKILL after 5 s)."""
        for proc in [e.proc for e in self.emulators.values()] + list(self.masters.values()):
            if proc.poll() is None:
                proc.terminate()
        for proc in [e.proc for e in self.emulators.values()] + list(self.masters.values()):
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        self.emulators, self.masters = {}, {}


def scout_lab_unavailable(base: str = "scout") -> str:
    """Why the testbed cannot run here ('' when it can): a ``Lan``, and for Scouts ROS 1 and the emulator."""
    from flock_testbeds.lan.netns import unavailable

    why = unavailable()
    if why:
        return why
    if not shutil.which("fast-discovery-server") and not os.path.exists(
            os.path.join(os.path.dirname(sys.executable), "fast-discovery-server")):
        return "no fast-discovery-server (the Fast DDS wheels; bash scripts/setup.sh)"
    return scout.ros1_unavailable() if base == "scout" else ""


def run_trials(lab: ScoutLab, seeds: list[int], theta: float = 0.0, warm_up: float = 3.0, ready_timeout: float = 180.0,
               wall_timeout: float = 900.0, report: Any = None, timeout: float = 0.0) -> list[dict[str, Any]]:
    """Run one trial per seed through ``lab`` (started here); return the driver's "trial" events.

    Waits for the graph (every LD node), then for every Scout's bridge to reach its emulator, then runs a
    ``warm_up`` s trial (not returned: the first trial of a graph pays for its start-up). ``timeout``: simulated
    s before a trial times out (0 = the trial manager's). ``report(text)`` gets progress lines.
    """
    say = report or (lambda text: None)
    with lab, DriverProcess(lab) as driver:
        try:
            started = time.monotonic()
            driver.ready(timeout=ready_timeout)
            if lab.scouts is not None:
                lab.scouts.wait_linked(range(lab.config.robots), lab.setup.scout_topic, ready_timeout)
            say(f"{lab.setup.base}: ready in {time.monotonic() - started:.1f} s")
            if warm_up > 0:
                driver.trial(seeds[0] + 10_000, theta, timeout=warm_up, wall_timeout=wall_timeout)
            out = []
            for seed in seeds:
                before = time.monotonic()
                trial = driver.trial(seed, theta, wall_timeout=wall_timeout, timeout=timeout)
                trial["base"] = lab.setup.base
                if lab.scouts is not None:
                    trial["scouts"] = lab.scouts.summary(before)
                say(f"{lab.setup.base}: seed {seed} " + ", ".join(f"{key}={trial.get(key, float('nan')):.3f}"
                                                                     for key in ("T", "D", "I", "C")))
                out.append(trial)
            return out
        except Exception:
            for name in lab.exited():
                say(f"process {name} exited; its log ends:\n{lab.tail(name)}")
            raise

