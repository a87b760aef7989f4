"""The robot model: a differential-drive disc with four IR sensors, described by a YAML file.

Shipped models live in ``flocking_core/ld/robots/`` (moorebot); any file with the same keys works.
The same validation helpers serve the simulator's world files (flocking_core.world.layout).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from flocking_core.checks import (
    ModelError,
    flag,
    mapping,
    number,
    package_dir,
    read_yaml,
    require,
    resolve_data_file,
)
from flocking_core.ld.actuation import BASES


@dataclass(frozen=True)
class RobotModel:
    """A differential-drive disc robot with four IR range sensors (all SI units, angles in rad)."""

    name: str = "moorebot"
    radius: float = 0.12
    wheel_base: float = 0.20
    max_wheel_speed: float = 0.30
    mass: float = 1.5
    ir_angles: tuple[float, ...] = tuple(math.radians(a) for a in (60.0, 20.0, -20.0, -60.0))
    ir_min_range: float = 0.10
    ir_max_range: float = 0.80
    ir_trigger: float = 0.25
    avoid_speed: float = 0.15
    avoid_hold_spin: bool = True  # keep a spin's direction until the front is clear (flocking_core.ld.law)
    base: str = "wheels"  # how the base takes commands: wheels (WheelSpeeds) or twist (Twist on cmd_vel)

    def ir_angle_array(self) -> np.ndarray:
        """IR mounting angles (rad, robot frame, counter-clockwise from ahead) as an array."""
        return np.asarray(self.ir_angles, dtype=np.float64)


def robot_from_dict(data: Any, source: str = "<robot>") -> RobotModel:
    """Validate a parsed robot document and build a RobotModel."""
    data = mapping(data, source)
    ir = mapping(require(data, "ir", source), f"{source}: ir")
    angles = require(ir, "angles_deg", f"{source}: ir")
    if not isinstance(angles, list) or len(angles) != 4:
        raise ModelError(f"{source}: ir.angles_deg: expected a list of 4 mounting angles, got {angles!r}")
    radius = number(require(data, "radius", source), f"{source}: radius", 0.01, 1.0)
    ir_min = number(require(ir, "min_range", f"{source}: ir"), f"{source}: ir.min_range", 0.0, 10.0)
    ir_max = number(require(ir, "max_range", f"{source}: ir"), f"{source}: ir.max_range", ir_min, 10.0)
    return RobotModel(
        name=str(require(data, "name", source)),
        radius=radius,
        wheel_base=number(require(data, "wheel_base", source), f"{source}: wheel_base", 0.01, 2 * radius),
        max_wheel_speed=number(require(data, "max_wheel_speed", source), f"{source}: max_wheel_speed", 0.01, 5.0),
        mass=number(data.get("mass", 1.5), f"{source}: mass", 0.01, 100.0),
        ir_angles=tuple(math.radians(number(a, f"{source}: ir.angles_deg[{i}]", -180, 180))
                        for i, a in enumerate(angles)),
        ir_min_range=ir_min,
        ir_max_range=ir_max,
        ir_trigger=number(require(ir, "trigger_distance", f"{source}: ir"), f"{source}: ir.trigger_distance",
                          ir_min, ir_max),
        avoid_speed=number(require(data, "avoid_speed", source), f"{source}: avoid_speed", 0.0, 5.0),
        avoid_hold_spin=flag(data.get("avoid_hold_spin", True), f"{source}: avoid_hold_spin"),
        base=_base(data.get("base", "wheels"), f"{source}: base"),
    )


def _base(value: Any, where: str) -> str:
    """Validate a robot model's ``base`` (one of ``actuation.BASES``)."""
    if value not in BASES:
        raise ModelError(f"{where}: expected one of {', '.join(BASES)}, got {value!r}")
    return str(value)


def load_robot(name_or_path: str | RobotModel = "moorebot") -> RobotModel:
    """Load a shipped robot model by name or a robot YAML file by path."""
    if isinstance(name_or_path, RobotModel):
        return name_or_path
    folder = package_dir("flocking_core.ld", "robots")
    path = resolve_data_file(str(name_or_path), "robot", folder, sorted(p.stem for p in folder.glob("*.yaml")))
    return robot_from_dict(read_yaml(path), source=str(path))
