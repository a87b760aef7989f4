"""The arena's static shapes from a world, without ROS: outline, areas A and B, cylinders, wall boxes.

Everything is in the ``world`` frame (REP-103, m): the arena is the square [0, side] x [0, side] on
the floor (z = 0), z up. Heights are for drawing only: the simulation is planar.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from flocking_core.world.layout import World

OBSTACLE_HEIGHT = 0.15  # m: drawn height of cylinders and walls
ROBOT_HEIGHT = 0.06  # m: drawn height of a robot's disc
LINE_WIDTH = 0.02  # m: outline and area borders, the X on a failed robot
AREA_COLOURS = {"start": (0.2, 0.7, 0.3, 0.25), "goal": (0.95, 0.8, 0.1, 0.25)}  # RGBA: A green, B yellow
OUTLINE_COLOUR = (0.85, 0.85, 0.85, 1.0)
OBSTACLE_COLOUR = (0.45, 0.35, 0.3, 1.0)


@dataclass(frozen=True)
class Box:
    """A box on the floor: centre (m), size along its own x and y (m), yaw about z (rad), height (m)."""

    x: float
    y: float
    length: float
    width: float
    yaw: float
    height: float


@dataclass(frozen=True)
class Arena:
    """The static shapes of a world, ready to draw."""

    name: str
    side: float  # m
    outline: tuple[tuple[float, float], ...]  # closed loop of (x, y) corners (m)
    areas: dict[str, Box]  # "start" (A) and "goal" (B): flat boxes of height 0
    cylinders: tuple[tuple[float, float, float], ...]  # (x, y, radius) in m
    walls: tuple[Box, ...]


def arena_of(world: World) -> Arena:
    """Return the drawable shapes of ``world``."""
    s = float(world.arena_side)
    areas = {}
    for which in ("start", "goal"):
        x0, y0, x1, y1 = (float(v) for v in world.area_array(which))
        areas[which] = Box(0.5 * (x0 + x1), 0.5 * (y0 + y1), x1 - x0, y1 - y0, 0.0, 0.0)
    walls = []
    for x1, y1, x2, y2, half in world.segments.tolist():
        length = math.hypot(x2 - x1, y2 - y1)
        walls.append(Box(0.5 * (x1 + x2), 0.5 * (y1 + y2), length + 2.0 * half, 2.0 * half,
                         math.atan2(y2 - y1, x2 - x1), OBSTACLE_HEIGHT))
    cylinders = tuple((float(x), float(y), float(r)) for x, y, r in world.cylinders.tolist())
    return Arena(world.name, s, ((0.0, 0.0), (s, 0.0), (s, s), (0.0, s), (0.0, 0.0)), areas, cylinders,
                 tuple(walls))


def cross_points(x: float, y: float, radius: float) -> list[tuple[float, float]]:
    """Return the X on a failed robot at (x, y) (m): two strokes across its disc, 4 line-list points."""
    d = radius / math.sqrt(2.0)
    return [(x - d, y - d), (x + d, y + d), (x - d, y + d), (x + d, y - d)]
