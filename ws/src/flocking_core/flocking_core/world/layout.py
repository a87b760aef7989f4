"""Worlds and robot models as validated YAML data.

World frame (REP-103): origin at the outer corner of the start area A, x and y along the arena
walls, z up; metres. Walls are the lines x = 0, y = 0, x = L, y = L.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from flocking_core.checks import ModelError, mapping, number, package_dir, point, read_yaml, require, resolve_data_file
from flocking_core.ld.robot import RobotModel, load_robot, robot_from_dict

# The most robots a world may hold: the counter layouts of the random draws (failures, sensing
# noise) give every robot its own draws up to 2^20 robots; memory and time grow linearly on the
# engine's cell-list path (docs/SCALE.md).
MAX_WORLD_ROBOTS = 1 << 20
MAX_ARENA_SIDE = 500.0  # m: the obstacle proximity grids (0.1 m cells, int64) take 8 * (side / 0.1)^2 bytes each

__all__ = ["World", "WorldError", "RobotModel", "load_world", "load_robot", "list_worlds", "world_from_dict",
           "robot_from_dict", "with_robot_count", "MAX_WORLD_ROBOTS"]


class WorldError(ModelError):
    """A world file is missing, malformed or describes an impossible layout."""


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
        """Centre (x, y) of the goal area B, world frame (m)."""
        x0, y0, x1, y1 = self.goal_area
        return (0.5 * (x0 + x1), 0.5 * (y0 + y1))

    def area_array(self, which: str) -> np.ndarray:
        """Return the start (``which="start"``) or goal area as (x_min, y_min, x_max, y_max), world frame (m)."""
        return np.asarray(self.start_area if which == "start" else self.goal_area, dtype=np.float64)


def _area(data: Any, where: str, side: float) -> tuple[float, float, float, float]:
    data = mapping(data, where)
    x0, y0 = point(require(data, "corner", where), f"{where}.corner")
    size = number(require(data, "size", where), f"{where}.size", 0.0, side)
    if size <= 0.0 or x0 < 0.0 or y0 < 0.0 or x0 + size > side + 1e-9 or y0 + size > side + 1e-9:
        raise WorldError(f"{where}: square at ({x0}, {y0}) of size {size} does not lie inside the {side} m arena",
                         f"{where}: does not lie inside the arena")
    return (x0, y0, x0 + size, y0 + size)


def _optional_list(data: dict[str, Any], key: str, source: str) -> list[Any]:
    """``data[key]`` as a list; an absent or empty key gives []."""
    value = data.get(key) or []
    if not isinstance(value, list):
        raise WorldError(f"{source}: {key}: expected a list, got {type(value).__name__}")
    return value


def _circle_hits_box(x: float, y: float, r: float, box: tuple[float, float, float, float]) -> bool:
    nearest_x = min(max(x, box[0]), box[2])
    nearest_y = min(max(y, box[1]), box[3])
    return (x - nearest_x) ** 2 + (y - nearest_y) ** 2 < r * r


def world_from_dict(data: Any, source: str = "<world>") -> World:
    """Validate a parsed world document and build a World; errors (WorldError) name the file and field."""
    try:
        return _world_from_dict(data, source)
    except WorldError:
        raise
    except ModelError as error:
        raise WorldError(str(error), error.public) from None


def _overlap(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> bool:
    """Whether two boxes (x_min, y_min, x_max, y_max) share area (touching edges do not)."""
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _world_from_dict(data: Any, source: str) -> World:
    data = mapping(data, source)
    name = require(data, "name", source)
    if not isinstance(name, str) or not name:
        raise WorldError(f"{source}: name: expected a non-empty string, got {name!r}",
                         f"{source}: name: expected a non-empty string")
    side = number(require(data, "arena_side", source), f"{source}: arena_side", 0.5, MAX_ARENA_SIDE)
    robots = require(data, "robots", source)
    if isinstance(robots, bool) or not isinstance(robots, int) or not 1 <= robots <= MAX_WORLD_ROBOTS:
        raise WorldError(f"{source}: robots: expected an integer in [1, {MAX_WORLD_ROBOTS}], got {robots!r}",
                         f"{source}: robots: expected an integer in [1, {MAX_WORLD_ROBOTS}]")
    start = _area(require(data, "start_area", source), f"{source}: start_area", side)
    goal = _area(require(data, "goal_area", source), f"{source}: goal_area", side)
    if _overlap(start, goal):
        raise WorldError(f"{source}: goal_area overlaps start_area: a trial would end before it starts "
                         "(the goal area must lie apart from the start area)")

    cylinders = []
    for index, item in enumerate(_optional_list(data, "cylinders", source)):
        where = f"{source}: cylinders[{index}]"
        item = mapping(item, where)
        x = number(require(item, "x", where), f"{where}.x")
        y = number(require(item, "y", where), f"{where}.y")
        radius = number(require(item, "radius", where), f"{where}.radius", 0.01, side / 2)
        if x - radius < 0.0 or y - radius < 0.0 or x + radius > side or y + radius > side:
            raise WorldError(f"{where}: cylinder at ({x}, {y}) with radius {radius} is outside the {side} m arena",
                             f"{where}: outside the arena")
        if _circle_hits_box(x, y, radius, start):
            raise WorldError(f"{where}: cylinder at ({x}, {y}) overlaps the start area",
                             f"{where}: overlaps the start area")
        cylinders.append((x, y, radius))

    segments = []
    for index, item in enumerate(_optional_list(data, "segments", source)):
        where = f"{source}: segments[{index}]"
        item = mapping(item, where)
        x1, y1 = point(require(item, "start", where), f"{where}.start")
        x2, y2 = point(require(item, "end", where), f"{where}.end")
        thickness = number(require(item, "thickness", where), f"{where}.thickness", 0.001, 1.0)
        for px, py in ((x1, y1), (x2, y2)):
            if not (0.0 <= px <= side and 0.0 <= py <= side):
                raise WorldError(f"{where}: end point ({px}, {py}) is outside the {side} m arena",
                                 f"{where}: an end point is outside the arena")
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


def list_worlds() -> list[str]:
    """Names of the worlds shipped with the package."""
    return sorted(path.stem for path in package_dir("flocking_core.world", "worlds").glob("*.yaml"))


def load_world(name_or_path: str | World) -> World:
    """Load a shipped world by name (``obs1``, ``obs2``, ``real``) or any world YAML file by path."""
    if isinstance(name_or_path, World):
        return name_or_path
    folder = package_dir("flocking_core.world", "worlds")
    try:
        path = resolve_data_file(str(name_or_path), "world", folder, list_worlds())
        data = read_yaml(path)
    except ModelError as error:
        raise WorldError(str(error), error.public) from None
    return world_from_dict(data, source=str(path.name if path.parent == folder else path))


def with_robot_count(name_or_path: str | World, robots: int) -> World:
    """Load a world (see load_world) with its robot count replaced by ``robots`` (0 keeps the world's own)."""
    world = load_world(name_or_path)
    if robots and robots != world.robots:
        world = replace(world, robots=robots)
    return world
