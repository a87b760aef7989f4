"""World geometry: ray casts and disc contacts (numba, world frame, metres); start poses live in ``start``.

Obstacles are cylinders ``(x, y, radius)`` and oriented boxes built from barrier segments
``(cx, cy, ux, uy, half_length, half_thickness)``; the arena walls are x = 0, y = 0, x = L, y = L.

A proximity grid culls obstacles before any ray cast or contact test: cell (ix, iy) of side
GRID_CELL holds a bit mask of the obstacles that come within a given reach of any point of the
cell (bit c: cylinder c, bit n_cyl + b: box b, WALL_BIT: the walls). Obstacles past bit 61 are
always tested.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flocking_core.world.start import START_CLEARANCE as START_CLEARANCE  # re-exported: start poses moved
from flocking_core.world.start import sample_start_poses as sample_start_poses
from flocking_core.world.start import start_poses as start_poses

INF = math.inf
GRID_CELL = 0.1  # m
WALL_BIT = 62
ALL_OBSTACLES = -1  # a mask with every bit set


@njit(cache=True, error_model="numpy", inline="always")
def obstacle_bit(index: int) -> int:
    """Mask bit of obstacle ``index`` (cylinders first, then boxes); shared bits past 61."""
    return 1 << min(index, 61)


def build_proximity_grid(side: float, cylinders: np.ndarray, boxes: np.ndarray, reach: float) -> np.ndarray:
    """(cells, cells) int64 masks of the obstacles within ``reach`` (m) of each cell (see module doc)."""
    cells = int(math.ceil(side / GRID_CELL))
    centres = (np.arange(cells) + 0.5) * GRID_CELL
    cx, cy = np.meshgrid(centres, centres, indexing="ij")
    margin = reach + GRID_CELL * math.sqrt(0.5)  # cell centre to any point of the cell
    grid = np.zeros((cells, cells), dtype=np.int64)
    for c, (x, y, radius) in enumerate(cylinders):
        near = np.hypot(cx - x, cy - y) - radius < margin
        grid[near] |= obstacle_bit(c)
    for b, box in enumerate(boxes):
        rx = cx - box[0]
        ry = cy - box[1]
        along = np.maximum(np.abs(rx * box[2] + ry * box[3]) - box[4], 0.0)
        across = np.maximum(np.abs(-rx * box[3] + ry * box[2]) - box[5], 0.0)
        grid[np.hypot(along, across) < margin] |= obstacle_bit(len(cylinders) + b)
    wall_distance = np.minimum(np.minimum(cx, cy), np.minimum(side - cx, side - cy))
    grid[wall_distance < margin] |= 1 << WALL_BIT
    return grid


@njit(cache=True, error_model="numpy", inline="always")
def grid_mask(grid: np.ndarray, x: float, y: float) -> int:
    """Return the obstacle mask of the cell containing (x, y); every bit outside the arena."""
    ix = int(math.floor(x / GRID_CELL))
    iy = int(math.floor(y / GRID_CELL))
    if ix < 0 or iy < 0 or ix >= grid.shape[0] or iy >= grid.shape[1]:
        return ALL_OBSTACLES
    return grid[ix, iy]


def segments_to_boxes(segments: np.ndarray) -> np.ndarray:
    """Barrier segments (x1, y1, x2, y2, half_thickness) -> boxes (cx, cy, ux, uy, half_len, half_thick)."""
    boxes = np.zeros((len(segments), 6), dtype=np.float64)
    for index, (x1, y1, x2, y2, half_thickness) in enumerate(segments):
        length = math.hypot(x2 - x1, y2 - y1)
        boxes[index] = (0.5 * (x1 + x2), 0.5 * (y1 + y2), (x2 - x1) / length, (y2 - y1) / length, 0.5 * length,
                        half_thickness)
    return boxes


@njit(cache=True, error_model="numpy", inline="always")
def ray_circle(ox: float, oy: float, dx: float, dy: float, cx: float, cy: float, radius: float) -> float:
    """Distance along the unit ray (o, d) to a circle; 0 if o is inside; inf on a miss."""
    fx = ox - cx
    fy = oy - cy
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - radius * radius
    if c <= 0.0:
        return 0.0
    if b > 0.0:
        return INF
    disc = b * b - c
    if disc < 0.0:
        return INF
    return -b - math.sqrt(disc)


@njit(cache=True, error_model="numpy", inline="always")
def _slab(origin: float, direction: float, half: float, t_near: float, t_far: float) -> tuple[float, float]:
    """Clip the ray parameter interval [t_near, t_far] to one slab |origin + t*direction| <= half."""
    if abs(direction) < 1e-12:
        if origin < -half or origin > half:
            return INF, -INF
        return t_near, t_far
    t1 = (-half - origin) / direction
    t2 = (half - origin) / direction
    if t1 > t2:
        t1, t2 = t2, t1
    return max(t_near, t1), min(t_far, t2)


@njit(cache=True, error_model="numpy", inline="always")
def ray_box(ox: float, oy: float, dx: float, dy: float, box: np.ndarray) -> float:
    """Distance along the unit ray (o, d) to an oriented box (slab test); 0 inside; inf on a miss."""
    rx = ox - box[0]
    ry = oy - box[1]
    # Ray in the box frame: a along the box axis, b across it.
    t_near, t_far = _slab(rx * box[2] + ry * box[3], dx * box[2] + dy * box[3], box[4], -INF, INF)
    t_near, t_far = _slab(-rx * box[3] + ry * box[2], -dx * box[3] + dy * box[2], box[5], t_near, t_far)
    if t_near > t_far or t_far < 0.0:
        return INF
    return max(t_near, 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def ray_walls(ox: float, oy: float, dx: float, dy: float, side: float) -> float:
    """Distance along the unit ray (o, d), starting inside the arena, to its walls."""
    t = INF
    if dx > 1e-12:
        t = min(t, (side - ox) / dx)
    elif dx < -1e-12:
        t = min(t, -ox / dx)
    if dy > 1e-12:
        t = min(t, (side - oy) / dy)
    elif dy < -1e-12:
        t = min(t, -oy / dy)
    return max(t, 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def box_closest_point(px: float, py: float, box: np.ndarray) -> tuple[float, float]:
    """Return the point of an oriented box nearest to (px, py), in world coordinates."""
    rx = px - box[0]
    ry = py - box[1]
    a = min(max(rx * box[2] + ry * box[3], -box[4]), box[4])
    b = min(max(-rx * box[3] + ry * box[2], -box[5]), box[5])
    return box[0] + a * box[2] - b * box[3], box[1] + a * box[3] + b * box[2]


@njit(cache=True, error_model="numpy")
def push_out_of_obstacles(x: float, y: float, radius: float, side: float, cylinders: np.ndarray,
                          boxes: np.ndarray, grid: np.ndarray) -> tuple[float, float]:
    """Move a disc centre the least distance so that it overlaps no wall, cylinder or box.

    ``grid`` is a proximity grid built with reach >= radius.
    """
    mask = grid_mask(grid, x, y)
    if mask == 0:
        return x, y
    n_cyl = cylinders.shape[0]
    for c in range(n_cyl):
        if not mask & obstacle_bit(c):
            continue
        ddx = x - cylinders[c, 0]
        ddy = y - cylinders[c, 1]
        reach = radius + cylinders[c, 2]
        d2 = ddx * ddx + ddy * ddy
        if d2 < reach * reach:
            d = math.sqrt(d2)
            if d < 1e-12:
                ddx, ddy, d = 1.0, 0.0, 1.0
            x = cylinders[c, 0] + ddx / d * reach
            y = cylinders[c, 1] + ddy / d * reach
    for b in range(boxes.shape[0]):
        if not mask & obstacle_bit(n_cyl + b):
            continue
        qx, qy = box_closest_point(x, y, boxes[b])
        ddx = x - qx
        ddy = y - qy
        d2 = ddx * ddx + ddy * ddy
        if d2 < radius * radius:
            d = math.sqrt(d2)
            if d < 1e-12:
                # Centre inside the box: leave across the nearer long face.
                rx = x - boxes[b, 0]
                ry = y - boxes[b, 1]
                across = -rx * boxes[b, 3] + ry * boxes[b, 2]
                sign = 1.0 if across >= 0.0 else -1.0
                shift = boxes[b, 5] + radius - abs(across)
                x += sign * -boxes[b, 3] * shift
                y += sign * boxes[b, 2] * shift
            else:
                x = qx + ddx / d * radius
                y = qy + ddy / d * radius
    x = min(max(x, radius), side - radius)
    y = min(max(y, radius), side - radius)
    return x, y


@njit(cache=True, error_model="numpy")
def resolve_contacts(px: np.ndarray, py: np.ndarray, movable: np.ndarray, radius: float, side: float,
                     cylinders: np.ndarray, boxes: np.ndarray, grid: np.ndarray, iterations: int) -> None:
    """Separate overlapping discs in place: robots from obstacles and walls, then from each other.

    Immovable robots (failed ones) are never moved; a movable robot overlapping one moves the whole
    way. Robots pushed by another are pushed out of obstacles again, up to ``iterations`` rounds.
    ``grid`` is a proximity grid built with reach >= radius.
    """
    n = px.shape[0]
    reach2 = 4.0 * radius * radius
    for i in range(n):
        if movable[i]:
            px[i], py[i] = push_out_of_obstacles(px[i], py[i], radius, side, cylinders, boxes, grid)
    pushed = np.zeros(n, dtype=np.bool_)
    for _ in range(iterations):
        moved = False
        for i in range(n):
            for j in range(i + 1, n):
                ddx = px[j] - px[i]
                ddy = py[j] - py[i]
                d2 = ddx * ddx + ddy * ddy
                if d2 >= reach2 or not (movable[i] or movable[j]):
                    continue
                d = math.sqrt(d2)
                if d < 1e-12:
                    ddx, ddy, d = 1.0, 0.0, 1.0
                overlap = 2.0 * radius - d
                nx = ddx / d
                ny = ddy / d
                share_i = 0.5 if (movable[i] and movable[j]) else (1.0 if movable[i] else 0.0)
                share_j = 1.0 - share_i
                px[i] -= nx * overlap * share_i
                py[i] -= ny * overlap * share_i
                px[j] += nx * overlap * share_j
                py[j] += ny * overlap * share_j
                pushed[i] = share_i > 0.0
                pushed[j] = share_j > 0.0
                moved = True
        if not moved:
            break
        for i in range(n):
            if pushed[i]:
                px[i], py[i] = push_out_of_obstacles(px[i], py[i], radius, side, cylinders, boxes, grid)
                pushed[i] = False
