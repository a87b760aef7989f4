"""Motion, contacts and the end of a cycle in every lane (numba): ``kinematics.drive_step`` and ``loop.end_cycle``.

The contact rounds are ``geometry.resolve_contacts``' in every lane at once: the pairs (i, j > i)
in index order, each push seen by the pairs after it, up to ``CONTACT_ITERATIONS`` rounds; a lane
whose round moved nothing would move nothing in later rounds either, so rounds stop when no lane
moved. Layout and differences: ``trial.lane_cycle``.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flocking_core.trial.lane_cycle import F_BX, F_BY, F_H, F_LEFT, F_RIGHT, F_X, F_Y, union_mask
from flocking_core.trial.lane_geometry import push_from_box, push_from_cylinder
from flocking_core.trial.lane_math import HALF, ONE, TINY, TWO, ZERO, select, sincos, wrap
from flocking_core.trial.lane_shapes import C_DT, C_RADIUS, C_SIDE, C_WHEEL_BASE, LaneShapes
from flocking_core.world.geometry import obstacle_bit
from flocking_core.world.kinematics import CONTACT_ITERATIONS

CONTACT_MARGIN = np.float32(1.0 + 1e-5)  # the box contact test's squared reach over radius^2: float32 rounding room


@njit(cache=True, error_model="numpy")
def push_out(rob: np.ndarray, i: int, move: np.ndarray, radius: float, shapes: LaneShapes) -> None:
    """``geometry.push_out_of_obstacles`` of robot ``i`` in the lanes where ``move[i]`` is set.

    An obstacle that no such lane's disc overlaps (tested without square roots) is skipped.
    """
    cylinders, boxes, side = shapes.cylinders, shapes.boxes, shapes.consts[C_SIDE]
    lanes = rob.shape[2]
    some = False
    for w in range(lanes):
        some |= move[i, w]
    if not some:
        return
    mask = union_mask(shapes.contact_grid, rob, i)
    n_cyl = cylinders.shape[0]
    for q in range(n_cyl if mask != 0 else 0):
        cx, cy, reach = cylinders[q, 0], cylinders[q, 1], radius + cylinders[q, 2]
        inside = False
        for w in range(lanes):
            ddx, ddy = rob[F_X, i, w] - cx, rob[F_Y, i, w] - cy
            inside |= move[i, w] & (ddx * ddx + ddy * ddy < reach * reach)
        if inside and mask & obstacle_bit(q):
            for w in range(lanes):
                x, y = push_from_cylinder(rob[F_X, i, w], rob[F_Y, i, w], radius, cx, cy, cylinders[q, 2])
                rob[F_X, i, w] = select(move[i, w], x, rob[F_X, i, w])
                rob[F_Y, i, w] = select(move[i, w], y, rob[F_Y, i, w])
    touch2 = radius * radius * CONTACT_MARGIN
    for b in range(boxes.shape[0] if mask != 0 else 0):
        bx, by, ux, uy, hl, ht = boxes[b, 0], boxes[b, 1], boxes[b, 2], boxes[b, 3], boxes[b, 4], boxes[b, 5]
        inside = False
        for w in range(lanes):
            rx, ry = rob[F_X, i, w] - bx, rob[F_Y, i, w] - by
            a = max(abs(rx * ux + ry * uy) - hl, ZERO)
            c = max(abs(-rx * uy + ry * ux) - ht, ZERO)
            inside |= move[i, w] & (a * a + c * c < touch2)
        if inside and mask & obstacle_bit(n_cyl + b):
            for w in range(lanes):
                x, y = push_from_box(rob[F_X, i, w], rob[F_Y, i, w], radius, bx, by, ux, uy, hl, ht)
                rob[F_X, i, w] = select(move[i, w], x, rob[F_X, i, w])
                rob[F_Y, i, w] = select(move[i, w], y, rob[F_Y, i, w])
    for w in range(lanes):
        rob[F_X, i, w] = select(move[i, w], min(max(rob[F_X, i, w], radius), side - radius), rob[F_X, i, w])
        rob[F_Y, i, w] = select(move[i, w], min(max(rob[F_Y, i, w], radius), side - radius), rob[F_Y, i, w])


@njit(cache=True, error_model="numpy")
def push_pairs(rob: np.ndarray, failed: np.ndarray, radius: float, pushed: np.ndarray, moved: np.ndarray) -> bool:
    """One contact round over the pairs (i, j > i) in every lane; tells whether any lane moved a robot."""
    n, lanes = rob.shape[1], rob.shape[2]
    reach2 = (TWO * radius) * (TWO * radius)
    diameter = TWO * radius
    any_moved = False
    for i in range(n):
        for j in range(i + 1, n):
            hit = False
            for w in range(lanes):
                ddx = rob[F_X, j, w] - rob[F_X, i, w]
                ddy = rob[F_Y, j, w] - rob[F_Y, i, w]
                hit |= ddx * ddx + ddy * ddy < reach2
            if not hit:
                continue
            any_moved = True
            for w in range(lanes):
                ddx = rob[F_X, j, w] - rob[F_X, i, w]
                ddy = rob[F_Y, j, w] - rob[F_Y, i, w]
                d2 = ddx * ddx + ddy * ddy
                mi, mj = not failed[i, w], not failed[j, w]
                act = (d2 < reach2) & (mi | mj)
                d = math.sqrt(d2)
                tiny = d < TINY
                ddx, ddy, d = select(tiny, ONE, ddx), select(tiny, ZERO, ddy), select(tiny, ONE, d)
                overlap = select(act, diameter - d, ZERO) / d
                nx, ny = ddx, ddy
                share_i = select(mi & mj, HALF, select(mi, ONE, ZERO))
                share_j = ONE - share_i
                rob[F_X, i, w] -= nx * overlap * share_i
                rob[F_Y, i, w] -= ny * overlap * share_i
                rob[F_X, j, w] += nx * overlap * share_j
                rob[F_Y, j, w] += ny * overlap * share_j
                pushed[i, w] = select(act, share_i > ZERO, pushed[i, w])
                pushed[j, w] = select(act, share_j > ZERO, pushed[j, w])
                moved[w] |= act
    return any_moved


@njit(cache=True, error_model="numpy")
def lane_drive(rob: np.ndarray, failed: np.ndarray, shapes: LaneShapes, pushed: np.ndarray,
               moved: np.ndarray) -> None:
    """Advance every working robot of every lane one cycle at its wheel speeds, then resolve contacts."""
    n, lanes = rob.shape[1], rob.shape[2]
    wheel_base, radius, dt = shapes.consts[C_WHEEL_BASE], shapes.consts[C_RADIUS], shapes.consts[C_DT]
    for i in range(n):
        for w in range(lanes):
            works = not failed[i, w]
            v = HALF * (rob[F_LEFT, i, w] + rob[F_RIGHT, i, w])
            omega = (rob[F_RIGHT, i, w] - rob[F_LEFT, i, w]) / wheel_base
            h = rob[F_H, i, w]
            s, c = sincos(h + HALF * omega * dt)
            rob[F_X, i, w] += select(works, v * dt * c, ZERO)
            rob[F_Y, i, w] += select(works, v * dt * s, ZERO)
            rob[F_H, i, w] = select(works, wrap(h + omega * dt), h)
            pushed[i, w] = works
    for i in range(n):
        push_out(rob, i, pushed, radius, shapes)
    for _ in range(CONTACT_ITERATIONS):
        pushed[:, :] = False
        moved[:] = False
        if not push_pairs(rob, failed, radius, pushed, moved):
            break
        for i in range(n):
            push_out(rob, i, pushed, radius, shapes)


@njit(cache=True, error_model="numpy")
def lane_end_cycle(rob: np.ndarray, failed: np.ndarray, entered: np.ndarray, goal_step: np.ndarray,
                   steps: np.ndarray, goal_area: np.ndarray, path: np.ndarray, new: np.ndarray) -> None:
    """``loop.end_cycle`` in every lane (``steps[w]`` cycles done): ``path`` (n, W; float64) grows, robots enter B.

    ``new[w]``: how many entered B in lane w.
    """
    x0, y0 = np.float32(goal_area[0]), np.float32(goal_area[1])
    x1, y1 = np.float32(goal_area[2]), np.float32(goal_area[3])
    new[:] = 0.0
    for i in range(rob.shape[1]):
        for w in range(rob.shape[2]):  # few arrays a loop, so that LLVM's alias checks let it vectorise
            ddx, ddy = rob[F_X, i, w] - rob[F_BX, i, w], rob[F_Y, i, w] - rob[F_BY, i, w]
            step = math.sqrt(ddx * ddx + ddy * ddy)
            path[i, w] += select(failed[i, w], 0.0, np.float64(step))
        for w in range(rob.shape[2]):
            x, y = rob[F_X, i, w], rob[F_Y, i, w]
            now = (not entered[i, w]) & (x0 <= x) & (x <= x1) & (y0 <= y) & (y <= y1)
            entered[i, w] |= now
            goal_step[i, w] = steps[w] if now else goal_step[i, w]
            new[w] += select(now, 1.0, 0.0)
