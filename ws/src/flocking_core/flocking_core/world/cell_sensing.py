"""Range/bearing and IR casts over a cell list: the results of ``sensing`` without its (n, n) distances (numba).

The grid (``flocking_core.world.cells``) holds every robot at the poses of the cycle, with cells
of side h >= the sensor range and >= the IR robot reach (2 * radius + cast range). Squared
distances are computed as ``sensing.pairwise_d2`` computes them, and ties in range are broken by
robot index, so the neighbours, their order and every IR reading are identical to the direct
functions' (tests/test_cells.py checks it).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flocking_core.world.cells import COL, NEXT, ROW, bucket, cell_coord, gather
from flocking_core.world.geometry import grid_mask
from flocking_core.world.sensing import ir_clamp, ir_obstacles, ir_robot, ir_walls, neighbour_bearings


@njit(cache=True, error_model="numpy")
def sense_neighbours_cells(i: int, px: np.ndarray, py: np.ndarray, cos_h: np.ndarray, sin_h: np.ndarray,
                           sensor_range: float, limit: int, range_noise: float, bearing_noise: float, seed: int,
                           step: int, h: float, head: np.ndarray, links: np.ndarray, order: np.ndarray,
                           ranges: np.ndarray, bear_x: np.ndarray, bear_y: np.ndarray) -> int:
    """``sensing.sense_neighbours`` of robot ``i`` over the grid (side ``h`` m >= sensor_range); returns k."""
    x = px[i]
    y = py[i]
    col = cell_coord(x, h)
    row = cell_coord(y, h)
    range2 = sensor_range * sensor_range
    count = 0
    for dc in range(-1, 2):
        for dr in range(-1, 2):
            c = col + dc
            w = row + dr
            j = head[bucket(c, w, head.shape[0])]
            while j >= 0:
                if j != i and links[j, COL] == c and links[j, ROW] == w:
                    ddx = px[j] - x
                    ddy = py[j] - y
                    dj = ddx * ddx + ddy * ddy
                    if dj <= range2:
                        # insertion by (squared distance, index): the order of a scan in index order
                        slot = count
                        while slot > 0 and (ranges[slot - 1] > dj or (ranges[slot - 1] == dj and order[slot - 1] > j)):
                            if slot < limit:
                                order[slot] = order[slot - 1]
                                ranges[slot] = ranges[slot - 1]
                            slot -= 1
                        if slot < limit:
                            order[slot] = j
                            ranges[slot] = dj
                        if count < limit:
                            count += 1
                j = links[j, NEXT]
    neighbour_bearings(i, px, py, cos_h, sin_h, count, range_noise, bearing_noise, seed, step, order, ranges,
                       bear_x, bear_y)
    return count


@njit(cache=True, error_model="numpy")
def cast_ir_cells(i: int, px: np.ndarray, py: np.ndarray, cos_h: np.ndarray, sin_h: np.ndarray, radius: float,
                  ir_cos: np.ndarray, ir_sin: np.ndarray, cast_range: float, min_range: float, max_range: float,
                  side: float, cylinders: np.ndarray, boxes: np.ndarray, grid: np.ndarray, h: float,
                  head: np.ndarray, links: np.ndarray, near: np.ndarray, out: np.ndarray) -> None:
    """``sensing.cast_ir`` of robot ``i`` over the grid (cells of side >= 2 radius + cast_range, m); near: scratch."""
    x = px[i]
    y = py[i]
    for k in range(ir_cos.shape[0]):
        out[k] = max_range
    mask = grid_mask(grid, x, y)
    found = gather(x, y, 2.0 * radius + cast_range, -1, px, py, h, head, links, near)
    near_robot = found > 1  # robot i itself is always found
    if mask == 0 and not near_robot:
        return
    c = cos_h[i]
    s = sin_h[i]
    ir_walls(x, y, c, s, mask, radius, ir_cos, ir_sin, side, out)
    for q in range(found):
        j = near[q]
        if j != i:
            ir_robot(x, y, c, s, radius, ir_cos, ir_sin, px[j], py[j], out)
    ir_obstacles(x, y, c, s, mask, radius, ir_cos, ir_sin, cylinders, boxes, out)
    ir_clamp(cast_range, min_range, max_range, out)
