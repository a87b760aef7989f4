"""Worlds and robot models as validated YAML data.

World frame (REP-103): origin at the outer corner of the start area A, x and y along the arena
walls, z up; metres. Walls are the lines x = 0, y = 0, x = L, y = L.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml


class WorldError(ValueError):
    """A world or robot file is missing, malformed or describes an impossible layout."""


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

    def ir_angle_array(self) -> np.ndarray:
        return np.asarray(self.ir_angles, dtype=np.float64)


@dataclass(frozen=True)
class World:
    """An arena with start/goal areas and obstacles; arrays are world frame, metres."""

    name: str
    arena_side: float
    robots: int
    start_area: tuple[float, float, float, float]  # x_min, y_min, x_max, y_max
    goal_area: tuple[float, float, float, float]
    cylinders: np.ndarray = field(repr=False)  # (n_cyl, 3): x, y, radius
    segments: np.ndarray = field(repr=False)  # (n_seg, 5): x1, y1, x2, y2, half thickness
    description: str = ""
    source: str = ""

    @property
    def goal_centre(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.goal_area
        return (0.5 * (x0 + x1), 0.5 * (y0 + y1))

    def area_array(self, which: str) -> np.ndarray:
        return np.asarray(self.start_area if which == "start" else self.goal_area, dtype=np.float64)


def _get(data: dict[str, Any], key: str, where: str) -> Any:
    if key not in data:
        raise WorldError(f"{where}: missing key '{key}'")
    return data[key]


def _number(value: Any, where: str, low: float = -math.inf, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise WorldError(f"{where}: expected a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise WorldError(f"{where}: must be finite, got {number}")
    if not low <= number <= high:
        raise WorldError(f"{where}: {number} is outside [{low}, {high}]")
    return number


def _point(value: Any, where: str) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise WorldError(f"{where}: expected a point [x, y], got {value!r}")
    return (_number(value[0], f"{where}[0]"), _number(value[1], f"{where}[1]"))


def _mapping(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise WorldError(f"{where}: expected a mapping, got {type(value).__name__}")
    return value


def _area(data: Any, where: str, side: float) -> tuple[float, float, float, float]:
    data = _mapping(data, where)
    x0, y0 = _point(_get(data, "corner", where), f"{where}.corner")
    size = _number(_get(data, "size", where), f"{where}.size", 0.0, side)
    if size <= 0.0 or x0 < 0.0 or y0 < 0.0 or x0 + size > side + 1e-9 or y0 + size > side + 1e-9:
        raise WorldError(f"{where}: square at ({x0}, {y0}) of size {size} does not lie inside the {side} m arena")
    return (x0, y0, x0 + size, y0 + size)


def _circle_hits_box(x: float, y: float, r: float, box: tuple[float, float, float, float]) -> bool:
    nearest_x = min(max(x, box[0]), box[2])
    nearest_y = min(max(y, box[1]), box[3])
    return (x - nearest_x) ** 2 + (y - nearest_y) ** 2 < r * r


def world_from_dict(data: Any, source: str = "<world>") -> World:
    """Validate a parsed world document and build a World; errors name the file and field."""
    data = _mapping(data, source)
    name = _get(data, "name", source)
    if not isinstance(name, str) or not name:
        raise WorldError(f"{source}: name: expected a non-empty string, got {name!r}")
    side = _number(_get(data, "arena_side", source), f"{source}: arena_side", 0.5, 100.0)
    robots = _get(data, "robots", source)
    if isinstance(robots, bool) or not isinstance(robots, int) or not 1 <= robots <= 200:
        raise WorldError(f"{source}: robots: expected an integer in [1, 200], got {robots!r}")
    start = _area(_get(data, "start_area", source), f"{source}: start_area", side)
    goal = _area(_get(data, "goal_area", source), f"{source}: goal_area", side)

    cylinders = []
    raw_cylinders = data.get("cylinders") or []
    if not isinstance(raw_cylinders, list):
        raise WorldError(f"{source}: cylinders: expected a list, got {type(raw_cylinders).__name__}")
    for index, item in enumerate(raw_cylinders):
        where = f"{source}: cylinders[{index}]"
        item = _mapping(item, where)
        x = _number(_get(item, "x", where), f"{where}.x")
        y = _number(_get(item, "y", where), f"{where}.y")
        radius = _number(_get(item, "radius", where), f"{where}.radius", 0.01, side / 2)
        if x - radius < 0.0 or y - radius < 0.0 or x + radius > side or y + radius > side:
            raise WorldError(f"{where}: cylinder at ({x}, {y}) with radius {radius} is outside the {side} m arena")
        if _circle_hits_box(x, y, radius, start):
            raise WorldError(f"{where}: cylinder at ({x}, {y}) overlaps the start area")
        cylinders.append((x, y, radius))

    segments = []
    raw_segments = data.get("segments") or []
    if not isinstance(raw_segments, list):
        raise WorldError(f"{source}: segments: expected a list, got {type(raw_segments).__name__}")
    for index, item in enumerate(raw_segments):
        where = f"{source}: segments[{index}]"
        item = _mapping(item, where)
        x1, y1 = _point(_get(item, "start", where), f"{where}.start")
        x2, y2 = _point(_get(item, "end", where), f"{where}.end")
        thickness = _number(_get(item, "thickness", where), f"{where}.thickness", 0.001, 1.0)
        for px, py in ((x1, y1), (x2, y2)):
            if not (0.0 <= px <= side and 0.0 <= py <= side):
                raise WorldError(f"{where}: end point ({px}, {py}) is outside the {side} m arena")
        if math.hypot(x2 - x1, y2 - y1) < 1e-6:
            raise WorldError(f"{where}: start and end coincide")
        segments.append((x1, y1, x2, y2, thickness / 2))

    description = data.get("description", "")
    return World(
        name=name,
        arena_side=side,
        robots=robots,
        start_area=start,
        goal_area=goal,
        cylinders=np.array(cylinders, dtype=np.float64).reshape(-1, 3),
        segments=np.array(segments, dtype=np.float64).reshape(-1, 5),
        description=str(description),
        source=source,
    )


def robot_from_dict(data: Any, source: str = "<robot>") -> RobotModel:
    """Validate a parsed robot document and build a RobotModel."""
    data = _mapping(data, source)
    ir = _mapping(_get(data, "ir", source), f"{source}: ir")
    angles = _get(ir, "angles_deg", f"{source}: ir")
    if not isinstance(angles, list) or len(angles) != 4:
        raise WorldError(f"{source}: ir.angles_deg: expected a list of 4 mounting angles, got {angles!r}")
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
    )


def _package_dir(kind: str) -> Path:
    return Path(str(resources.files("swarm_sim") / kind))


def list_worlds() -> list[str]:
    """Names of the worlds shipped with the package."""
    return sorted(path.stem for path in _package_dir("worlds").glob("*.yaml"))


def _read_yaml(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise WorldError(f"cannot read {path}: {error.strerror}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise WorldError(f"{path}: not valid YAML: {error}") from None


def _resolve(name_or_path: str, kind: str, known: list[str]) -> Path:
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml"):
        if not candidate.is_file():
            raise WorldError(f"{kind} file {name_or_path} does not exist")
        return candidate
    path = _package_dir(kind + "s") / f"{name_or_path}.yaml"
    if not path.is_file():
        raise WorldError(f"unknown {kind} '{name_or_path}' (known: {', '.join(known)}; or give a path to a .yaml file)")
    return path


def load_world(name_or_path: str | World) -> World:
    """Load a shipped world by name (``obs1``, ``obs2``, ``real``) or any world YAML file by path."""
    if isinstance(name_or_path, World):
        return name_or_path
    path = _resolve(str(name_or_path), "world", list_worlds())
    return world_from_dict(_read_yaml(path), source=str(path.name if path.parent == _package_dir("worlds") else path))


def load_robot(name_or_path: str | RobotModel = "moorebot") -> RobotModel:
    """Load a shipped robot model by name or a robot YAML file by path."""
    if isinstance(name_or_path, RobotModel):
        return name_or_path
    known = sorted(path.stem for path in _package_dir("robots").glob("*.yaml"))
    path = _resolve(str(name_or_path), "robot", known)
    return robot_from_dict(_read_yaml(path), source=str(path))
