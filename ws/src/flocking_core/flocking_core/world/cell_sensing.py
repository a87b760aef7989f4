"""Range/bearing and IR casts over a cell list: the results of ``sensing`` without its (n, n) distances (numba).

Two sorted grids (``flocking_core.world.cells.sort_cells``) hold every robot at the poses of the
cycle: one with cells of side h >= half the sensor range, one with h >= the IR robot reach
(2 * radius + cast range); a query reads the robots of its buckets in contiguous runs. Squared
distances are computed as ``sensing.pairwise_d2`` computes them, and ties in range are broken by
robot index, so the neighbours, their order and every IR reading are identical to the direct
functions' (tests/test_cells.py checks it).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flocking_core.world.cells import query_runs, ring_runs
from flocking_core.world.geometry import grid_mask
from flocking_core.world.sensing import ir_clamp, ir_obstacles, ir_robot, ir_walls, neighbour_bearings

RING_MARGIN = 1.0 - 1e-9  # the outer ring is skipped once the list's worst squared range is below (h^2 * this)


@njit(cache=True, error_model="numpy", inline="always")
def _insert_runs(i: int, x: float, y: float, runs: int, visit: np.ndarray, coords: np.ndarray, limit: int,
                 count: int, worst: float, order: np.ndarray, ranges: np.ndarray) -> tuple[int, float]:
    """Insert the robots of ``visit``'s first ``runs`` runs into the list (order, ranges) of robot ``i`` at (x, y).

    Insertion by (squared distance, index), at most ``limit`` entries, of the robots not farther
    than ``worst`` (m^2); returns the new (count, worst).
    """
    for q in range(runs):
        for k in range(visit[q, 0], visit[q, 1]):
            ddx = coords[0, k] - x
            ddy = coords[1, k] - y
            dj = ddx * ddx + ddy * ddy
            if dj > worst:
                continue
            j = int(coords[2, k])
            if j == i:
                continue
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
            if count == limit and limit > 0:
                worst = ranges[limit - 1]
    return count, worst


@njit(cache=True, error_model="numpy", inline="always")
def sense_neighbours_cells(i: int, px: np.ndarray, py: np.ndarray, cos_h: np.ndarray, sin_h: np.ndarray,
                           sensor_range: float, limit: int, range_noise: float, bearing_noise: float, seed: int,
                           step: int, h: float, start: np.ndarray, coords: np.ndarray, visit: np.ndarray,
                           order: np.ndarray, ranges: np.ndarray, bear_x: np.ndarray, bear_y: np.ndarray) -> int:
    """``sensing.sense_neighbours`` of robot ``i`` over a sorted grid (cells of side ``h`` >= sensor_range / 2, m).

    ``start``, ``coords``: the grid (``cells.sort_cells``); ``visit`` (25, 2): scratch. Returns k.
    Cells of half the range: the 5 x 5 cells scanned cover 6.25 M^2 against 9 M^2 for 3 x 3; the
    3 x 3 centre comes first, and the outer ring (every robot in it at least h away) is skipped
    once ``limit`` robots nearer than h are listed: the list cannot change. Any scan order gives
    the same list (insertion by distance and index, pruning only beyond the current worst).
    """
    x = px[i]
    y = py[i]
    range2 = sensor_range * sensor_range
    worst = range2  # no robot farther than this can enter the list any more (ties by index may)
    count = 0
    if h >= sensor_range:
        count, worst = _insert_runs(i, x, y, query_runs(x, y, h, 1, start, visit), visit, coords, limit, count,
                                    worst, order, ranges)
    else:
        count, worst = _insert_runs(i, x, y, query_runs(x, y, h, 1, start, visit), visit, coords, limit, count,
                                    worst, order, ranges)
        if not (count == limit and limit > 0 and worst < h * h * RING_MARGIN):
            count, worst = _insert_runs(i, x, y, ring_runs(x, y, h, start, visit), visit, coords, limit, count,
                                        worst, order, ranges)
    neighbour_bearings(i, px, py, cos_h, sin_h, count, range_noise, bearing_noise, seed, step, order, ranges,
                       bear_x, bear_y)
    return count


@njit(cache=True, error_model="numpy", inline="always")
def cast_ir_cells(i: int, px: np.ndarray, py: np.ndarray, cos_h: np.ndarray, sin_h: np.ndarray, radius: float,
                  ir_cos: np.ndarray, ir_sin: np.ndarray, cast_range: float, min_range: float, max_range: float,
                  side: float, cylinders: np.ndarray, boxes: np.ndarray, grid: np.ndarray, h: float,
                  start: np.ndarray, coords: np.ndarray, visit: np.ndarray, near: np.ndarray, out: np.ndarray) -> None:
    """``sensing.cast_ir`` of robot ``i`` over a sorted grid (cells of side >= 2 radius + cast_range, m).

    ``start``, ``coords``: the grid (``cells.sort_cells``); ``visit`` (25, 2) and ``near``: scratch.
    """
    x = px[i]
    y = py[i]
    for k in range(ir_cos.shape[0]):
        out[k] = max_range
    mask = grid_mask(grid, x, y)
    reach2 = (2.0 * radius + cast_range) ** 2
    found = 0
    for q in range(query_runs(x, y, h, 1, start, visit)):
        for k in range(visit[q, 0], visit[q, 1]):
            ddx = coords[0, k] - x
            ddy = coords[1, k] - y
            if ddx * ddx + ddy * ddy < reach2 and int(coords[2, k]) != i:
                near[found] = k
                found += 1
    if mask == 0 and found == 0:
        return
    c = cos_h[i]
    s = sin_h[i]
    ir_walls(x, y, c, s, mask, radius, ir_cos, ir_sin, side, out)
    for q in range(found):
        ir_robot(x, y, c, s, radius, ir_cos, ir_sin, coords[0, near[q]], coords[1, near[q]], out)
    ir_obstacles(x, y, c, s, mask, radius, ir_cos, ir_sin, cylinders, boxes, out)
    ir_clamp(cast_range, min_range, max_range, out)
