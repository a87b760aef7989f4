"""Motion and contacts over a cell list: the results of ``kinematics.drive_step`` in O(n) (numba, world frame, m).

``geometry.resolve_contacts`` separates overlapping pairs (i, j > i) in index order, each push
seen by the pairs after it. Here each round first lists, from a grid, the pairs nearer than
2 * (radius + slack) and takes them in (i, j) order; a pair the direct loop pushes is always
listed as long as neither robot has moved more than ``slack`` since the listing, and when a push
moves one farther, the pairs after it are listed again from the poses of that moment. The
pushes, their order and the poses are therefore identical (test_cells.py checks it). A round
takes the previous round's list again when that list is a full one (no listing after a push
within the round) and no robot has moved more than the slack since it was made: the same
argument covers it, and most rounds of a big swarm then cost no listing.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flocking_core.ld.law import wrap_angle
from flocking_core.world.cells import query_runs, sort_cells
from flocking_core.world.geometry import push_out_of_obstacles
from flocking_core.world.kinematics import CONTACT_ITERATIONS

CONTACT_SLACK = 0.5  # slack of the contact grid, in robot radii: cells of side (2 + slack) * radius


@njit(cache=True, error_model="numpy")
def close_pairs(px: np.ndarray, py: np.ndarray, h: float, first: int, after: int, start: np.ndarray,
                coords: np.ndarray, key: np.ndarray, visit: np.ndarray, near: np.ndarray) -> np.ndarray:
    """Pairs (i, j > i) nearer than ``h`` (m), from (first, after) on in (i, j) order, as a (pairs, 2) array.

    Sorts the robots into the grid (``start``, ``coords``, ``key``; cells of side h) first;
    ``visit`` (25, 2) and ``near`` (n,) are scratch.
    """
    n = px.shape[0]
    sort_cells(px, py, h, start, coords, key)
    h2 = h * h
    pairs = np.empty((n + 16, 2), dtype=np.int64)
    count = 0
    for i in range(first, n):
        found = 0
        for q in range(query_runs(px[i], py[i], h, 1, start, visit)):
            for k in range(visit[q, 0], visit[q, 1]):
                j = int(coords[2, k])
                ddx = coords[0, k] - px[i]
                ddy = coords[1, k] - py[i]
                if j > i and (i > first or j > after) and ddx * ddx + ddy * ddy < h2:
                    slot = found
                    while slot > 0 and near[slot - 1] > j:
                        near[slot] = near[slot - 1]
                        slot -= 1
                    near[slot] = j
                    found += 1
        if count + found > pairs.shape[0]:
            grown = np.empty((2 * (count + found), 2), dtype=np.int64)
            grown[:count] = pairs[:count]
            pairs = grown
        for q in range(found):
            pairs[count, 0] = i
            pairs[count, 1] = near[q]
            count += 1
    pairs = pairs[:count]
    return pairs


@njit(cache=True, error_model="numpy")
def resolve_contacts_cells(px: np.ndarray, py: np.ndarray, movable: np.ndarray, radius: float, side: float,
                           cylinders: np.ndarray, boxes: np.ndarray, grid: np.ndarray, iterations: int,
                           start: np.ndarray, coords: np.ndarray, key: np.ndarray, snap: np.ndarray,
                           pushed: np.ndarray) -> None:
    """``geometry.resolve_contacts`` over a grid (``cells.new_sorted_cells``); ``snap`` (2, n), ``pushed``: scratch.

    One numba kernel, long on purpose: the pair listing and the rounds that reuse it share their scratch in one
    compiled loop nest (a call per round would pay numba's reference counting at every robot).
    """
    n = px.shape[0]
    reach2 = 4.0 * radius * radius
    slack = CONTACT_SLACK * radius
    visit = np.zeros((25, 2), dtype=np.int64)
    for i in range(n):
        pushed[i] = False
        if movable[i]:
            px[i], py[i] = push_out_of_obstacles(px[i], py[i], radius, side, cylinders, boxes, grid)
    pairs = np.empty((0, 2), dtype=np.int64)
    listed_all = False  # whether ``pairs`` lists every pair from (0, 1) on, from the poses ``snap``
    for _ in range(iterations):
        moved = False
        if not listed_all:
            pairs = close_pairs(px, py, 2.0 * (radius + slack), 0, -1, start, coords, key, visit, key)
            snap[0, :] = px
            snap[1, :] = py
            listed_all = True
        p = 0
        while p < pairs.shape[0]:
            i = pairs[p, 0]
            j = pairs[p, 1]
            p += 1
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
            if max((px[i] - snap[0, i]) ** 2 + (py[i] - snap[1, i]) ** 2,
                   (px[j] - snap[0, j]) ** 2 + (py[j] - snap[1, j]) ** 2) > slack * slack:
                pairs = close_pairs(px, py, 2.0 * (radius + slack), i, j, start, coords, key, visit, key)
                snap[0, :] = px
                snap[1, :] = py
                p = 0
                listed_all = False
        if not moved:
            break
        for i in range(n):
            if pushed[i]:
                px[i], py[i] = push_out_of_obstacles(px[i], py[i], radius, side, cylinders, boxes, grid)
                pushed[i] = False
                if (px[i] - snap[0, i]) ** 2 + (py[i] - snap[1, i]) ** 2 > slack * slack:
                    listed_all = False


@njit(cache=True, error_model="numpy")
def drive_step_cells(px: np.ndarray, py: np.ndarray, heading: np.ndarray, left: np.ndarray, right: np.ndarray,
                     movable: np.ndarray, wheel_base: float, radius: float, side: float, cylinders: np.ndarray,
                     boxes: np.ndarray, contact_grid: np.ndarray, dt: float, start: np.ndarray, coords: np.ndarray,
                     key: np.ndarray, snap: np.ndarray, pushed: np.ndarray) -> None:
    """``kinematics.drive_step`` with contacts over a grid (see ``resolve_contacts_cells``)."""
    for i in range(px.shape[0]):
        if not movable[i]:
            continue
        v = 0.5 * (left[i] + right[i])
        w = (right[i] - left[i]) / wheel_base
        mid = heading[i] + 0.5 * w * dt
        px[i] += v * dt * math.cos(mid)
        py[i] += v * dt * math.sin(mid)
        heading[i] = wrap_angle(heading[i] + w * dt)
    resolve_contacts_cells(px, py, movable, radius, side, cylinders, boxes, contact_grid, CONTACT_ITERATIONS,
                           start, coords, key, snap, pushed)
