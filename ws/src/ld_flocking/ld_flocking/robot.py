"""The robot model: a differential-drive disc with four IR sensors, described by a YAML file.

Shipped models live in ``ld_flocking/robots/`` (moorebot); any file with the same keys works.
The same validation helpers serve the simulator's world files (swarm_sim.world).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml


class ModelError(ValueError):
    """A robot or world file is missing, malformed or describes something impossible."""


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
    avoid_hold_spin: bool = True  # keep a spin's direction until the front is clear (ld_flocking.law)

    def ir_angle_array(self) -> np.ndarray:
        return np.asarray(self.ir_angles, dtype=np.float64)


def _get(data: dict[str, Any], key: str, where: str) -> Any:
    if key not in data:
        raise ModelError(f"{where}: missing key '{key}'")
    return data[key]


def _number(value: Any, where: str, low: float = -math.inf, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelError(f"{where}: expected a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ModelError(f"{where}: must be finite, got {number}")
    if not low <= number <= high:
        raise ModelError(f"{where}: {number} is outside [{low}, {high}]")
    return number


def _flag(value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise ModelError(f"{where}: expected true or false, got {value!r}")
    return value


def _point(value: Any, where: str) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ModelError(f"{where}: expected a point [x, y], got {value!r}")
    return (_number(value[0], f"{where}[0]"), _number(value[1], f"{where}[1]"))


def _mapping(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ModelError(f"{where}: expected a mapping, got {type(value).__name__}")
    return value


def robot_from_dict(data: Any, source: str = "<robot>") -> RobotModel:
    """Validate a parsed robot document and build a RobotModel."""
    data = _mapping(data, source)
    ir = _mapping(_get(data, "ir", source), f"{source}: ir")
    angles = _get(ir, "angles_deg", f"{source}: ir")
    if not isinstance(angles, list) or len(angles) != 4:
        raise ModelError(f"{source}: ir.angles_deg: expected a list of 4 mounting angles, got {angles!r}")
    radius = _number(_get(data, "radius", source), f"{source}: radius", 0.01, 1.0)
    ir_min = _number(_get(ir, "min_range", f"{source}: ir"), f"{source}: ir.min_range", 0.0, 10.0)
    ir_max = _number(_get(ir, "max_range", f"{source}: ir"), f"{source}: ir.max_range", ir_min, 10.0)
    return RobotModel(
        name=str(_get(data, "name", source)),
        radius=radius,
        wheel_base=_number(_get(data, "wheel_base", source), f"{source}: wheel_base", 0.01, 2 * radius),
        max_wheel_speed=_number(_get(data, "max_wheel_speed", source), f"{source}: max_wheel_speed", 0.01, 5.0),
        mass=_number(data.get("mass", 1.5), f"{source}: mass", 0.01, 100.0),
        ir_angles=tuple(math.radians(_number(a, f"{source}: ir.angles_deg[{i}]", -180, 180)) for i, a in enumerate(angles)),
        ir_min_range=ir_min,
        ir_max_range=ir_max,
        ir_trigger=_number(_get(ir, "trigger_distance", f"{source}: ir"), f"{source}: ir.trigger_distance", ir_min, ir_max),
        avoid_speed=_number(_get(data, "avoid_speed", source), f"{source}: avoid_speed", 0.0, 5.0),
        avoid_hold_spin=_flag(data.get("avoid_hold_spin", True), f"{source}: avoid_hold_spin"),
    )


def package_dir(package: str, kind: str) -> Path:
    """The folder of shipped data files ``kind`` (worlds, robots) of ``package``."""
    return Path(str(resources.files(package) / kind))


def _read_yaml(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise ModelError(f"cannot read {path}: {error.strerror}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ModelError(f"{path}: not valid YAML: {error}") from None


def _resolve(name_or_path: str, kind: str, folder: Path, known: list[str]) -> Path:
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml"):
        if not candidate.is_file():
            raise ModelError(f"{kind} file {name_or_path} does not exist")
        return candidate
    path = folder / f"{name_or_path}.yaml"
    if not path.is_file():
        raise ModelError(f"unknown {kind} '{name_or_path}' (known: {', '.join(known)}; or give a path to a .yaml file)")
    return path


def load_robot(name_or_path: str | RobotModel = "moorebot") -> RobotModel:
    """Load a shipped robot model by name or a robot YAML file by path."""
    if isinstance(name_or_path, RobotModel):
        return name_or_path
    folder = package_dir("ld_flocking", "robots")
    path = _resolve(str(name_or_path), "robot", folder, sorted(p.stem for p in folder.glob("*.yaml")))
    return robot_from_dict(_read_yaml(path), source=str(path))
