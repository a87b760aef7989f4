"""The lab's processes in a simulated graph: the overhead camera and tracker, and the live view.

With ``GraphConfig.sensing`` = ``tracker`` the graph adds the synthetic overhead camera
(``swarm_sim.camera_node``: it renders the simulator's ``/sim/poses``, in lockstep one frame per cycle, in real
time at 1/dt Hz) and the tracker (``overhead_tracker.tracker_node``: frames in, every robot's sensing and
``/robot_poses`` out, released by the trial manager's go), and the simulator publishes physics only. The
simulated camera is monochrome (mono8, a third of a colour frame's bytes) and its frames reliable (both ends on
one machine can afford repairs). The camera's exact floor calibration is written before either starts (the
tracker needs it at start-up). ``GraphConfig.tracker`` (a settings file, ``flock lab``'s camera options) sets
more of the tracker's parameters. With ``foxglove_port`` >= 0 the live view (``lab_view``) runs too.
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from flock_bringup.graph_config import GraphConfig, ros_args
from flocking_ros.sensing_mode import Sensing, continuous_floor

DRIVER_SOURCE = "ros"  # --camera-source ros: a ROS camera driver's topics, not a camera read by the tracker
CAMERA_DEFAULTS: dict[str, Any] = {"width": 1920, "height": 1080, "tilt_deg": 3.0, "mount_height": 4.5, "k1": -0.1,
                                   "marker_mode": "position"}


def write_calibration(world: str, camera: dict[str, Any]) -> Path:
    """Write the exact floor calibration of the camera ``camera`` over ``world``; return its path."""
    from flocking_core.vision.camera import Calibration, CameraModel, save_calibration
    from flocking_core.world.layout import load_world

    loaded = load_world(world)
    model = CameraModel.default(loaded.arena_side, int(camera["width"]), int(camera["height"]),
                                float(camera["tilt_deg"]), float(camera["mount_height"]), k1=float(camera["k1"]))
    path = Path(tempfile.gettempdir()) / (f"flock_calibration_{loaded.name}_{camera['width']}x{camera['height']}_"
                                          f"{camera['tilt_deg']}_{camera['mount_height']}_{camera['k1']}.yaml")
    partial = path.with_name(f"{path.name}.{os.getpid()}")  # graphs started side by side write the same file
    save_calibration(Calibration.from_camera(model), str(partial))
    os.replace(partial, path)
    return path


def lab_commands(config: GraphConfig, robots: int, sim: dict[str, Any]) -> dict[str, list[str]]:
    """Return the camera, tracker and live-view processes of ``config`` (``sim``: the simulator's parameters)."""
    python = sys.executable
    commands: dict[str, list[str]] = {}
    common = {"use_sim_time": not config.camera_source, "world": config.world}
    if config.camera_source:
        source = "" if config.camera_source == DRIVER_SOURCE else config.camera_source
        params = dict(config.tracker, **common, robots=robots, calibration=config.calibration, source=source)
        commands["overhead_tracker"] = [python, "-m", "overhead_tracker.tracker_node", *ros_args(params)]
    elif config.sensing == Sensing.TRACKER:
        camera = dict(CAMERA_DEFAULTS, **config.camera)
        if "marker_mode" in config.tracker:  # the synthetic camera draws the markers the tracker expects
            camera["marker_mode"] = config.tracker["marker_mode"]
        calibration = write_calibration(config.world, camera)
        floor = continuous_floor(config.sensing, config.mode)  # filmed on a timer, else one frame per step
        camera_params = dict(common, **camera, rate=1.0 / config.dt, trigger="timer" if floor else "poses",
                             reliable=True, mono=True)
        tracker_params = dict(dict(config.tracker, camera_timeout=1.0 if floor else 5.0), **common, robots=robots,
                              calibration=str(calibration), reliable_frames=True, marker_mode=camera["marker_mode"])
        if "robot_model" in sim:
            camera_params["robot_model"] = tracker_params["robot_model"] = sim["robot_model"]
        commands["overhead_camera"] = [python, "-m", "swarm_sim.camera_node", *ros_args(camera_params)]
        commands["overhead_tracker"] = [python, "-m", "overhead_tracker.tracker_node", *ros_args(tracker_params)]
    if config.foxglove_port >= 0:
        view = dict(common, robots=robots, foxglove=True, foxglove_port=config.foxglove_port)
        if "robot_model" in sim:
            view["robot_model"] = sim["robot_model"]
        commands["lab_view"] = [python, "-m", "lab_view.view_node", *ros_args(view)]
    return commands
