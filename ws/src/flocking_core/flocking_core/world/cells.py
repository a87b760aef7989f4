"""A uniform grid of cells (a cell list) over the plane, folded into O(n) memory (numba, world frame, m).

Robot r lies in cell (col, row) = (floor(x / h), floor(y / h)) of side h. The plane's cells are
folded onto a table of c x c buckets (c a power of two >= 8, c^2 >= 2n): cell (col, row) goes to
bucket (col mod c) + c * (row mod c), so the memory is a few words per robot whatever the arena's
size, the 5 x 5 cells around any point fall in 25 distinct buckets, and cells side by side in a row
are buckets side by side. Cells far apart may share a bucket: a query checks distances, so it
finds every robot within h of a point exactly once, in no particular order; each caller that
needs an order sorts by robot index, which keeps its results identical to a loop over all robots
in index order.

Two forms: a sorted grid (``sort_cells``: the robots in bucket order, rebuilt each time, queried
in contiguous runs) and linked buckets (``cells_insert``: robots added one at a time).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def table_side(n: int) -> int:
    """Return c, the side of the bucket table for ``n`` robots: the least power of two >= 8 with c^2 >= 2n."""
    side = 8
    while side * side < 2 * n:
        side *= 2
    return side


@njit(cache=True, error_model="numpy", inline="always")
def cell_coord(value: float, h: float) -> int:
    """Return the cell index along one axis of coordinate ``value`` (m) for cells of side ``h`` (m)."""
    return int(math.floor(value / h))


@njit(cache=True, error_model="numpy", inline="always")
def bucket(col: int, row: int, side: int) -> int:
    """Return the bucket of cell (col, row) in a table of side ``side`` (a power of two)."""
    return (col & (side - 1)) + (row & (side - 1)) * side


@njit(cache=True, error_model="numpy")
def new_cells(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Allocate linked buckets for ``n`` robots: (head (c^2,), next robot in the bucket (n,)), -1 for none."""
    side = table_side(n)
    return np.full(side * side, -1, dtype=np.int64), np.full(max(n, 1), -1, dtype=np.int64)


@njit(cache=True, error_model="numpy")
def cells_insert(r: int, x: float, y: float, h: float, head: np.ndarray, links: np.ndarray) -> None:
    """Add robot ``r`` at (x, y) (m) to the linked buckets (cells of side ``h``, m)."""
    side = int(math.sqrt(head.shape[0]) + 0.5)
    b = bucket(cell_coord(x, h), cell_coord(y, h), side)
    links[r] = head[b]
    head[b] = r


@njit(cache=True, error_model="numpy")
def new_sorted_cells(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Allocate a sorted grid for ``n`` robots: (start (c^2 + 1,), coords (3, n): x y index, key (n,) scratch)."""
    side = table_side(n)
    return np.zeros(side * side + 1, dtype=np.int64), np.zeros((3, max(n, 1))), np.zeros(max(n, 1), dtype=np.int64)


@njit(cache=True, error_model="numpy")
def sort_cells(px: np.ndarray, py: np.ndarray, h: float, start: np.ndarray, coords: np.ndarray,
               key: np.ndarray) -> None:
    """Sort the robots at (px, py) (m) into cells of side ``h`` (m) by bucket (a stable counting sort).

    Bucket b's robots are then ``coords[:, start[b]:start[b + 1]]`` = (x, y, robot index as a
    float), in index order. Time O(n + c^2) = O(n).
    """
    buckets = start.shape[0] - 1
    side = int(math.sqrt(buckets) + 0.5)
    start[:] = 0
    for r in range(px.shape[0]):
        b = bucket(cell_coord(px[r], h), cell_coord(py[r], h), side)
        key[r] = b
        start[b + 1] += 1
    for b in range(buckets):
        start[b + 1] += start[b]
    for r in range(px.shape[0]):
        slot = start[key[r]]
        start[key[r]] = slot + 1
        coords[0, slot] = px[r]
        coords[1, slot] = py[r]
        coords[2, slot] = r
    for b in range(buckets, 0, -1):
        start[b] = start[b - 1]
    start[0] = 0


@njit(cache=True, error_model="numpy", inline="always")
def query_runs(x: float, y: float, h: float, span: int, start: np.ndarray, runs: np.ndarray) -> int:
    """Write the runs [lo, hi) of ``coords`` holding the cells within ``span`` (1 or 2) cells of (x, y) into ``runs``.

    ``runs`` is (25, 2) scratch; the centre row comes first, buckets side by side make one run.
    Returns the number of runs. Every robot within span * h (m) of (x, y) is in them, once.
    """
    side = int(math.sqrt(start.shape[0] - 1) + 0.5)
    col = cell_coord(x, h)
    row = cell_coord(y, h)
    width = 2 * span + 1
    count = 0
    last = -2
    for dr in range(width):
        base = ((row + (dr + span) % width - span) & (side - 1)) * side
        for dc in range(-span, span + 1):
            b = base + ((col + dc) & (side - 1))
            if b == last + 1:
                runs[count - 1, 1] = start[b + 1]
            else:
                runs[count, 0] = start[b]
                runs[count, 1] = start[b + 1]
                count += 1
            last = b
    return count


@njit(cache=True, error_model="numpy", inline="always")
def ring_runs(x: float, y: float, h: float, start: np.ndarray, runs: np.ndarray) -> int:
    """Write the runs of ``coords`` holding the 16 cells exactly 2 cells from (x, y)'s cell into ``runs``.

    The outer ring of ``query_runs``' 5 x 5 cells (span 2), whose 3 x 3 centre is span 1: rows -2
    and +2 (each one run, two where it wraps), then columns -2 and +2 of rows -1..1. Every robot of
    those cells is at least h (m, up to rounding) from (x, y). Returns the number of runs (<= 10).
    """
    side = int(math.sqrt(start.shape[0] - 1) + 0.5)
    col = cell_coord(x, h)
    row = cell_coord(y, h)
    count = 0
    for dr in (-2, 2):
        base = ((row + dr) & (side - 1)) * side
        last = -2
        for dc in range(-2, 3):
            b = base + ((col + dc) & (side - 1))
            if b == last + 1:
                runs[count - 1, 1] = start[b + 1]
            else:
                runs[count, 0] = start[b]
                runs[count, 1] = start[b + 1]
                count += 1
            last = b
    for dr in range(-1, 2):
        base = ((row + dr) & (side - 1)) * side
        for dc in (-2, 2):
            b = base + ((col + dc) & (side - 1))
            runs[count, 0] = start[b]
            runs[count, 1] = start[b + 1]
            count += 1
    return count
