"""What a simulated graph is made of (``GraphConfig``) and how its nodes get their ROS parameters."""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

from flocking_ros.sensing_mode import Sensing


@dataclass
class GraphConfig:
    """One graph: what ``flock up``, ``flock lab``, the emulated LAN and the containers start.

    robots 0 = the world's own count. ``flock_bringup.graph`` turns it into node command lines.
    """

    robots: int = 0
    world: str = "obs1"
    robot_model: str = "moorebot"  # robot model name or YAML path of every robot (simulator, manager, LD nodes)
    backend: str = "batch"
    mode: str = "lockstep"
    dt: float = 0.1
    time_scale: float = 1.0  # realtime mode: simulated seconds per wall second
    watchdog_timeout: float = 2.0
    record_dir: str = ""
    executor: str = "events"  # the LD hosts' executor: events (rclpy's EventsExecutor, the faster) or single
    extra_sim: dict[str, Any] = field(default_factory=dict)  # more ROS parameters of the simulator node
    extra_manager: dict[str, Any] = field(default_factory=dict)  # more ROS parameters of the trial manager
    ld_processes: int = 1  # processes sharing the LD nodes (robots dealt round-robin)
    solo_robots: tuple[int, ...] = ()  # robots whose LD node runs in a process of its own (e.g. to kill it)
    compose: bool = False  # simulator and trial manager in one process (one executor)
    log_dir: str = ""  # where each process's stdout/stderr go ('' = inherit)
    env: dict[str, str] = field(default_factory=dict)  # more environment of every node process (discovery)
    ld_env: dict[str, str] | None = None  # the LD processes' instead of ``env`` (None = ``env``)
    include_ld: bool = True  # False: no LD nodes (they run on the robots, ``flock lab``)
    discovery_server: str = ""  # "LISTEN:PORT": run a Fast DDS discovery server as process "discovery_server"
    sensing: str = Sensing.SIM.value  # sim (the simulator senses) or tracker (camera -> tracker, lab_graph)
    reposition: str = "teleport"  # teleport (the simulator places robots) or drive (the trial manager drives them)
    camera: dict[str, Any] = field(default_factory=dict)  # more ROS parameters of the synthetic camera (tracker)
    camera_source: str = ""  # a real camera (cv2.VideoCapture device, file or URL): no simulator, wall clock
    calibration: str = ""  # the real camera's calibration YAML (flock calibrate), with camera_source
    tracker: dict[str, Any] = field(default_factory=dict)  # more ROS parameters of the tracker (settings file, flags)
    foxglove_port: int = -1  # >= 0: run the live view (lab_view) with a Foxglove server on this port (0 = any)
    worlds_dir: str = ""  # world files goals may name ('' = the folder of ``world`` when it is a file, else none)
    companion_wait: float | None = None  # s: the LD nodes act this long after a range_bearing (None: default)
    max_sensing_age: float | None = None  # s: the LD nodes stop their base on older sensing (None: default)



def ros_args(params: dict[str, Any]) -> list[str]:
    """Turn ROS parameters into ``--ros-args -p name:=value ...`` (booleans as true/false, '' for an empty string)."""
    out = ["--ros-args"]
    for name, value in params.items():
        if isinstance(value, bool):
            value = "true" if value else "false"
        elif isinstance(value, str):
            value = value if value else "''"
        elif isinstance(value, (list, tuple)):  # a YAML sequence of one type (numbers as doubles)
            value = "[" + ", ".join(repr(float(v)) if not isinstance(v, str) else v for v in value) + "]"
        out += ["-p", f"{name}:={value}"]
    return out


def manager_worlds(world: str, worlds_dir: str = "") -> dict[str, str]:
    """Return the trial manager's ``world`` and ``worlds_dir`` parameters (absolute paths).

    A world given as a file makes its folder the worlds folder unless ``worlds_dir`` names one, so
    that the user who started the graph can run trials in it; ValueError when the file is not under
    ``worlds_dir``.
    """
    folder = os.path.abspath(worlds_dir) if worlds_dir else ""
    if os.path.splitext(world)[1] not in (".yaml", ".yml"):
        return {"world": world, "worlds_dir": folder}
    path = os.path.abspath(world)
    if not folder:
        return {"world": path, "worlds_dir": os.path.dirname(path)}
    real, root = os.path.realpath(path), os.path.realpath(folder)
    if os.path.commonpath([real, root]) != root:
        raise ValueError(f"--world {world} is not under --worlds-dir {worlds_dir}: the trial manager would refuse it")
    return {"world": path, "worlds_dir": folder}
