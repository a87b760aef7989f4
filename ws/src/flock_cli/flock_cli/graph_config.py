"""What a simulated graph is made of (``GraphConfig``) and how its nodes get their ROS parameters."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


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
    extra_manager: dict[str, Any] = field(default_factory=dict)  # more ROS parameters of the trial manager
    ld_processes: int = 1  # processes sharing the LD nodes (robots dealt round-robin)
    solo_robots: tuple[int, ...] = ()  # robots whose LD node runs in a process of its own (e.g. to kill it)
    compose: bool = False  # simulator and trial manager in one process (one executor)
    log_dir: str = ""  # where each process's stdout/stderr go ('' = inherit)
    env: dict[str, str] = field(default_factory=dict)  # more environment of every node process (discovery)
    ld_env: dict[str, str] | None = None  # the LD processes' instead of ``env`` (None = ``env``)
    include_ld: bool = True  # False: no LD nodes (they run on the robots, ``flock lab``)
    discovery_server: str = ""  # "LISTEN:PORT": run a Fast DDS discovery server as process "discovery_server"
    sensing: str = "sim"  # sim (the simulator emulates sensing) or tracker (camera -> tracker, flock_cli.lab_graph)
    reposition: str = "teleport"  # teleport (the simulator places robots) or drive (the trial manager drives them)
    camera: dict[str, Any] = field(default_factory=dict)  # more ROS parameters of the synthetic camera (tracker)
    camera_source: str = ""  # a real camera (cv2.VideoCapture device, file or URL): no simulator, wall clock
    calibration: str = ""  # the real camera's calibration YAML (flock calibrate), with camera_source
    foxglove_port: int = -1  # >= 0: run the live view (lab_view) with a Foxglove server on this port (0 = any)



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
