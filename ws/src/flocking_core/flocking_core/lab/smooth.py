"""Shortcutting planned paths in space-time without changing their timing (numba, metres, plan ticks).

Grid paths zig-zag between straight and diagonal moves, and every corner makes a differential-drive
robot lag. A robot's path between ticks a and b is replaced by the straight line from its position
at a to its position at b, covered at constant speed over the same ticks (never faster than before,
since a straight line is the shortest), when that line keeps its clearance from obstacles and passes
the planner's own check (``astar``) against every other robot's current path. Each accepted change
is checked against the others' latest paths, so the smoothed plan is as conflict-free as the grid one.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flocking_core.lab.astar import tick_ok

MAX_SPAN = 48  # ticks: the longest stretch replaced at once
SAMPLE = 0.02  # m between clearance samples along a shortcut


@njit(cache=True, error_model="numpy", nogil=True)
def point_clearance(x: float, y: float, side: float, cylinders: np.ndarray, boxes: np.ndarray) -> float:
    """Distance (m) from (x, y) to the nearest wall, cylinder or box; negative inside one."""
    best = min(min(x, y), min(side - x, side - y))
    for c in range(cylinders.shape[0]):
        best = min(best, math.hypot(x - cylinders[c, 0], y - cylinders[c, 1]) - cylinders[c, 2])
    for b in range(boxes.shape[0]):
        rx, ry = x - boxes[b, 0], y - boxes[b, 1]
        along = abs(rx * boxes[b, 2] + ry * boxes[b, 3]) - boxes[b, 4]
        across = abs(-rx * boxes[b, 3] + ry * boxes[b, 2]) - boxes[b, 5]
        outside = math.hypot(max(along, 0.0), max(across, 0.0))
        best = min(best, outside + min(max(along, across), 0.0))
    return best


@njit(cache=True, error_model="numpy", nogil=True)
def _line_clear(ax: float, ay: float, bx: float, by: float, need: float, side: float, cylinders: np.ndarray,
                boxes: np.ndarray) -> bool:
    """Tell whether every sample of the segment a -> b keeps ``need`` m from the obstacles."""
    samples = int(math.ceil(math.hypot(bx - ax, by - ay) / SAMPLE)) + 1
    for k in range(samples + 1):
        f = k / samples
        if point_clearance(ax + (bx - ax) * f, ay + (by - ay) * f, side, cylinders, boxes) < need:
            return False
    return True


@njit(cache=True, error_model="numpy", nogil=True)
def _shortcut_ok(path: np.ndarray, a: int, b: int, occ: np.ndarray, ends: np.ndarray, s_move: float,
                 s_static: float, hard_min: float) -> bool:
    """Tell whether the straight, uniform replacement of path[a..b] passes the conflict check at every tick."""
    for t in range(a, b):
        f0 = (t - a) / (b - a)
        f1 = (t + 1 - a) / (b - a)
        p0x = path[a, 0] + (path[b, 0] - path[a, 0]) * f0
        p0y = path[a, 1] + (path[b, 1] - path[a, 1]) * f0
        p1x = path[a, 0] + (path[b, 0] - path[a, 0]) * f1
        p1y = path[a, 1] + (path[b, 1] - path[a, 1]) * f1
        if not tick_ok(p0x, p0y, p1x, p1y, t, occ, ends, s_move, s_static, hard_min):
            return False
    return True


@njit(cache=True, error_model="numpy", nogil=True)
def shortcut_path(path: np.ndarray, end: int, occ: np.ndarray, s_move: float, s_static: float, hard_min: float,
                  transit: float, side: float, cylinders: np.ndarray, boxes: np.ndarray) -> None:
    """Shortcut ``path`` (T + 1, 2) in place up to tick ``end`` against occupants ``occ`` (m, T + 1, 2).

    ``transit`` (m): clearance a shortcut keeps from obstacles (less only where its ends have less).
    """
    ends = np.array([path[0, 0], path[0, 1], path[end, 0], path[end, 1]])
    a = 0
    while a < end:
        best = a + 1
        for b in range(min(end, a + MAX_SPAN), a + 1, -1):
            need = min(transit, point_clearance(path[a, 0], path[a, 1], side, cylinders, boxes),
                       point_clearance(path[b, 0], path[b, 1], side, cylinders, boxes)) - 1e-6
            if not _line_clear(path[a, 0], path[a, 1], path[b, 0], path[b, 1], need, side, cylinders, boxes):
                continue
            if _shortcut_ok(path, a, b, occ, ends, s_move, s_static, hard_min):
                best = b
                break
        if best > a + 1:
            for t in range(a + 1, best):
                f = (t - a) / (best - a)
                path[t, 0] = path[a, 0] + (path[best, 0] - path[a, 0]) * f
                path[t, 1] = path[a, 1] + (path[best, 1] - path[a, 1]) * f
        a = best
