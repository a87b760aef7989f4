"""A uniform grid of cells (a cell list) over the plane, hashed into O(n) memory (numba, world frame, m).

Robot r lies in cell (floor(x / h), floor(y / h)) of side h. Cells are hashed into a table of
``head`` buckets (a power of two, at least twice the robot count), so the memory is a few int64
per robot whatever the arena's size. ``links[r]`` holds (next robot in r's bucket, previous
robot in it, r's cell column, r's cell row); -1 ends a list. A query visits the 3 x 3 cells
around a point and keeps only the robots whose own cell is the visited one (two cells may share a
bucket), so it returns every robot within h of the point exactly once, in no particular order:
each caller that needs an order sorts by robot index, which keeps its results identical to a
loop over all robots in index order.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

NEXT, PREV, COL, ROW = range(4)
LINK_SIZE = 4


@njit(cache=True, error_model="numpy")
def table_size(n: int) -> int:
    """Return the bucket count for ``n`` robots: the least power of two >= max(2n, 16)."""
    size = 16
    while size < 2 * n:
        size *= 2
    return size


@njit(cache=True, error_model="numpy")
def new_cells(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Allocate (head, links) for ``n`` robots; 8 * (4n + table_size(n)) bytes."""
    return np.full(table_size(n), -1, dtype=np.int64), np.full((max(n, 1), LINK_SIZE), -1, dtype=np.int64)


@njit(cache=True, error_model="numpy", inline="always")
def cell_coord(value: float, h: float) -> int:
    """Return the cell index along one axis of coordinate ``value`` (m) for cells of side ``h`` (m)."""
    return int(math.floor(value / h))


@njit(cache=True, error_model="numpy", inline="always")
def bucket(col: int, row: int, buckets: int) -> int:
    """Return the hash bucket of cell (col, row) in a table of ``buckets`` (a power of two)."""
    return ((col * 73856093) ^ (row * 19349663)) & (buckets - 1)


@njit(cache=True, error_model="numpy")
def cells_insert(r: int, x: float, y: float, h: float, head: np.ndarray, links: np.ndarray) -> None:
    """Put robot ``r`` at (x, y) into its cell (at the front of its bucket's list)."""
    col = cell_coord(x, h)
    row = cell_coord(y, h)
    b = bucket(col, row, head.shape[0])
    first = head[b]
    links[r, NEXT] = first
    links[r, PREV] = -1
    links[r, COL] = col
    links[r, ROW] = row
    if first >= 0:
        links[first, PREV] = r
    head[b] = r


@njit(cache=True, error_model="numpy")
def cells_build(px: np.ndarray, py: np.ndarray, h: float, head: np.ndarray, links: np.ndarray) -> None:
    """Fill the grid with every robot at (px, py) (m)."""
    head[:] = -1
    for r in range(px.shape[0]):
        cells_insert(r, px[r], py[r], h, head, links)


@njit(cache=True, error_model="numpy")
def cells_move(r: int, x: float, y: float, h: float, head: np.ndarray, links: np.ndarray) -> None:
    """Move robot ``r``, now at (x, y), into its new cell if it left its old one."""
    col = cell_coord(x, h)
    row = cell_coord(y, h)
    if col == links[r, COL] and row == links[r, ROW]:
        return
    after = links[r, NEXT]
    before = links[r, PREV]
    if before >= 0:
        links[before, NEXT] = after
    else:
        head[bucket(links[r, COL], links[r, ROW], head.shape[0])] = after
    if after >= 0:
        links[after, PREV] = before
    cells_insert(r, x, y, h, head, links)


@njit(cache=True, error_model="numpy")
def gather(x: float, y: float, reach: float, above: int, px: np.ndarray, py: np.ndarray, h: float,
           head: np.ndarray, links: np.ndarray, out: np.ndarray) -> int:
    """Robots j > ``above`` with |p_j - (x, y)| < reach (m, reach <= h) into ``out``, ascending; returns the count."""
    col = cell_coord(x, h)
    row = cell_coord(y, h)
    reach2 = reach * reach
    count = 0
    for dc in range(-1, 2):
        for dr in range(-1, 2):
            c = col + dc
            w = row + dr
            j = head[bucket(c, w, head.shape[0])]
            while j >= 0:
                if j > above and links[j, COL] == c and links[j, ROW] == w:
                    ddx = px[j] - x
                    ddy = py[j] - y
                    if ddx * ddx + ddy * ddy < reach2:
                        slot = count
                        while slot > 0 and out[slot - 1] > j:
                            out[slot] = out[slot - 1]
                            slot -= 1
                        out[slot] = j
                        count += 1
                j = links[j, NEXT]
    return count
