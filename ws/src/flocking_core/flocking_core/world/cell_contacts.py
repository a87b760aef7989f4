"""Motion and contacts over a cell list: the results of ``kinematics.drive_step`` in O(n) (numba, world frame, m).

``geometry.resolve_contacts`` separates overlapping pairs (i, j > i) in index order, each push
seen by the pairs after it. Here robot i's candidates are the robots j > i of the 3 x 3 cells
around it within 2 * radius + slack, taken in index order, with the grid kept up to date as
robots are pushed; whenever i has moved more than ``slack`` since its candidates were gathered,
the rest are gathered again. A pair the direct loop would push is then always a candidate (the
robots after j have not moved meanwhile), so the pushes, their order and the poses are identical
(tests/test_cells.py checks it).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flocking_core.ld.law import wrap_angle
from flocking_core.world.cells import cells_build, cells_move, gather
from flocking_core.world.geometry import push_out_of_obstacles
from flocking_core.world.kinematics import CONTACT_ITERATIONS

CONTACT_SLACK = 0.5  # slack of the contact grid, in robot radii: cells of side (2 + slack) * radius


@njit(cache=True, error_model="numpy")
def resolve_contacts_cells(px: np.ndarray, py: np.ndarray, movable: np.ndarray, radius: float, side: float,
                           cylinders: np.ndarray, boxes: np.ndarray, grid: np.ndarray, iterations: int,
                           head: np.ndarray, links: np.ndarray, near: np.ndarray, pushed: np.ndarray) -> None:
    """``geometry.resolve_contacts`` over a contact grid (``head``, ``links``); ``near``, ``pushed`` are scratch."""
    n = px.shape[0]
    reach2 = 4.0 * radius * radius
    slack = CONTACT_SLACK * radius
    h = 2.0 * radius + slack
    for i in range(n):
        pushed[i] = False
        if movable[i]:
            px[i], py[i] = push_out_of_obstacles(px[i], py[i], radius, side, cylinders, boxes, grid)
    cells_build(px, py, h, head, links)
    for _ in range(iterations):
        moved = False
        for i in range(n):
            qx = px[i]
            qy = py[i]
            found = gather(qx, qy, h, i, px, py, h, head, links, near)
            k = 0
            while k < found:
                j = near[k]
                k += 1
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
                cells_move(i, px[i], py[i], h, head, links)
                cells_move(j, px[j], py[j], h, head, links)
                if (px[i] - qx) ** 2 + (py[i] - qy) ** 2 > slack * slack:
                    qx = px[i]
                    qy = py[i]
                    found = gather(qx, qy, h, j, px, py, h, head, links, near)
                    k = 0
        if not moved:
            break
        for i in range(n):
            if pushed[i]:
                px[i], py[i] = push_out_of_obstacles(px[i], py[i], radius, side, cylinders, boxes, grid)
                pushed[i] = False
                cells_move(i, px[i], py[i], h, head, links)


@njit(cache=True, error_model="numpy")
def drive_step_cells(px: np.ndarray, py: np.ndarray, heading: np.ndarray, left: np.ndarray, right: np.ndarray,
                     movable: np.ndarray, wheel_base: float, radius: float, side: float, cylinders: np.ndarray,
                     boxes: np.ndarray, contact_grid: np.ndarray, dt: float, head: np.ndarray, links: np.ndarray,
                     near: np.ndarray, pushed: np.ndarray) -> None:
    """``kinematics.drive_step`` with contacts over a cell list (see ``resolve_contacts_cells``)."""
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
                           head, links, near, pushed)
