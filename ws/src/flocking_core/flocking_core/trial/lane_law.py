"""Every robot's command of one cycle in every lane: goal bearing, neighbours, IR, the LD law and avoidance (numba).

``ld.controller.controller_update`` and ``ld.law.ld_step``/``avoid_collisions`` for one robot in
all lanes at once (layout and differences: ``trial.lane_cycle``). A failed robot gets zero wheel
speeds and keeps its controller state, as in the exact kernel.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flocking_core.trial.lane_cycle import (
    F_COS,
    F_CX,
    F_CY,
    F_H,
    F_HAS,
    F_LEFT,
    F_PH,
    F_PX,
    F_PY,
    F_RIGHT,
    F_SIN,
    F_SPIN,
    F_X,
    F_Y,
    L_BOIDS,
    L_CENTRING,
    L_K0,
    L_K1,
    L_K2,
    L_M,
    L_P,
    L_V,
    RAY_BEST,
    T_COMX,
    T_COMY,
    T_FRONT,
    T_GX,
    T_GY,
    T_HX,
    T_HY,
    T_NL,
    T_NR,
    cast_ir_lanes,
    neighbour_sums,
)
from flocking_core.trial.lane_math import HALF, ONE, TINY, ZERO, select, sincos, vector_angle, wrap
from flocking_core.trial.lane_shapes import (
    C_AVOID,
    C_GOAL_X,
    C_GOAL_Y,
    C_IR_MAX,
    C_IR_MIN,
    C_RADIUS,
    C_SIDE,
    C_TOP,
    C_TRIGGER,
    LaneShapes,
)


@njit(cache=True, error_model="numpy")
def goal_start(rob: np.ndarray, lane: np.ndarray, i: int, goal_x: float, goal_y: float, tmp: np.ndarray) -> None:
    """Goal bearing of robot ``i`` (``sensing.goal_vector``) and the start of its sums (CoM = P * goal) in ``tmp``.

    ``goal_x``, ``goal_y``: float32 (m).
    """
    for w in range(rob.shape[2]):
        c, s = rob[F_COS, i, w], rob[F_SIN, i, w]
        wx = goal_x - rob[F_X, i, w]
        wy = goal_y - rob[F_Y, i, w]
        d = math.sqrt(wx * wx + wy * wy)
        far = d >= TINY
        inv = ONE / select(far, d, ONE)
        gx = select(far, (c * wx + s * wy) * inv, ZERO)
        gy = select(far, (-s * wx + c * wy) * inv, ZERO)
        tmp[T_GX, w], tmp[T_GY, w] = gx, gy
        tmp[T_COMX, w] = lane[L_P, w] * gx
        tmp[T_COMY, w] = lane[L_P, w] * gy
        tmp[T_HX, w] = ZERO
        tmp[T_HY, w] = ZERO


@njit(cache=True, error_model="numpy")
def ir_inputs(rays: np.ndarray, consts: np.ndarray, ir_left: np.ndarray, ir_front: np.ndarray,
              tmp: np.ndarray) -> None:
    """Clamp the best hits into readings (``sensing.ir_clamp``) and reduce them to ``avoid_collisions``' inputs."""
    trigger, low, high = consts[C_TRIGGER], consts[C_IR_MIN], consts[C_IR_MAX]
    lanes = rays.shape[2]
    for w in range(lanes):
        tmp[T_NL, w] = trigger
        tmp[T_NR, w] = trigger
        tmp[T_FRONT, w] = ZERO
    for k in range(rays.shape[1]):
        left, front = ir_left[k], ir_front[k]
        for w in range(lanes):
            best = rays[RAY_BEST, k, w]
            reading = select(best <= trigger, min(max(best, low), high), high)
            if left:
                tmp[T_NL, w] = min(tmp[T_NL, w], reading)
            else:
                tmp[T_NR, w] = min(tmp[T_NR, w], reading)
            if front:
                tmp[T_FRONT, w] = select(reading < trigger, ONE, tmp[T_FRONT, w])


@njit(cache=True, error_model="numpy")
def law(rob: np.ndarray, lane: np.ndarray, failed: np.ndarray, i: int, consts: np.ndarray, hold: bool,
        tmp: np.ndarray, res: np.ndarray) -> None:
    """``controller_update`` of robot ``i`` in every lane from the sums and IR inputs in ``tmp``; see the module doc.

    A numba kernel body kept in one loop so that it stays one SIMD loop over lanes.
    """
    trigger, avoid, top = consts[C_TRIGGER], consts[C_AVOID], consts[C_TOP]
    for w in range(rob.shape[2]):
        x, y, h = rob[F_X, i, w], rob[F_Y, i, w], rob[F_H, i, w]
        has = rob[F_HAS, i, w] != ZERO
        x0 = select(has, rob[F_PX, i, w], x)
        y0 = select(has, rob[F_PY, i, w], y)
        h0 = select(has, rob[F_PH, i, w], h)
        dh = wrap(h - h0)
        s, c = sincos(h0 + HALF * dh)
        ex = c * (x - x0) + s * (y - y0)
        ey = -s * (x - x0) + c * (y - y0)
        s2, c2 = sincos(HALF * dh)
        prev_x, prev_y = rob[F_CX, i, w], rob[F_CY, i, w]
        ax = c2 * prev_x + s2 * prev_y - ex
        ay = -s2 * prev_x + c2 * prev_y - ey
        com_x, com_y = tmp[T_COMX, w], tmp[T_COMY, w]
        moved_x = select(has, c2 * ax + s2 * ay, com_x)
        moved_y = select(has, -s2 * ax + c2 * ay, com_y)
        boids = lane[L_BOIDS, w] != ZERO
        align = vector_angle(select(boids, tmp[T_HX, w], com_x - moved_x), select(boids, tmp[T_HY, w], com_y - moved_y))
        align = select(lane[L_CENTRING, w] != ZERO, ZERO, align)
        turn = lane[L_K0, w] * (align + lane[L_K1, w] * vector_angle(com_x, com_y))
        gain = (lane[L_M, w] + lane[L_K2, w] * com_x) / lane[L_M, w]
        left = (lane[L_V, w] - turn) * gain
        right = (lane[L_V, w] + turn) * gain
        near_l, near_r = tmp[T_NL, w], tmp[T_NR, w]
        triggered = (near_l < trigger) | (near_r < trigger)
        away = select(near_l <= near_r, -ONE, ONE)
        front = triggered & (tmp[T_FRONT, w] != ZERO)
        spin_prev = rob[F_SPIN, i, w]
        away = select(front & hold & (spin_prev != ZERO), spin_prev, away)
        spin = select(front, away, ZERO)
        left = select(triggered, select(front, -away * avoid, avoid * (ONE - HALF * away)), left)
        right = select(triggered, select(front, away * avoid, avoid * (ONE + HALF * away)), right)
        res[0, w] = left
        res[1, w] = right
        res[2, w] = spin
    for w in range(rob.shape[2]):
        works = not failed[i, w]
        top_w = top
        rob[F_LEFT, i, w] = select(works, min(max(res[0, w], -top_w), top_w), ZERO)
        rob[F_RIGHT, i, w] = select(works, min(max(res[1, w], -top_w), top_w), ZERO)
    for w in range(rob.shape[2]):
        works = not failed[i, w]
        rob[F_PX, i, w] = select(works, rob[F_X, i, w], rob[F_PX, i, w])
        rob[F_PY, i, w] = select(works, rob[F_Y, i, w], rob[F_PY, i, w])
        rob[F_PH, i, w] = select(works, rob[F_H, i, w], rob[F_PH, i, w])
        rob[F_CX, i, w] = select(works, tmp[T_COMX, w], rob[F_CX, i, w])
        rob[F_CY, i, w] = select(works, tmp[T_COMY, w], rob[F_CY, i, w])
        rob[F_HAS, i, w] = select(works, ONE, rob[F_HAS, i, w])
        rob[F_SPIN, i, w] = select(works, res[2, w], rob[F_SPIN, i, w])


@njit(cache=True, error_model="numpy")
def lane_commands(rob: np.ndarray, lane: np.ndarray, failed: np.ndarray, d2: np.ndarray, dist: np.ndarray,
                  shapes: LaneShapes, tmp: np.ndarray, rays: np.ndarray, res: np.ndarray, rank: np.ndarray,
                  rel: np.ndarray) -> None:
    """Wheel speeds of every robot in every lane (``F_LEFT``, ``F_RIGHT``) at the poses of the cycle."""
    consts = shapes.consts
    radius, trigger, side = consts[C_RADIUS], consts[C_TRIGGER], consts[C_SIDE]
    for i in range(rob.shape[1]):
        for w in range(rob.shape[2]):
            s, c = sincos(rob[F_H, i, w])
            rob[F_SIN, i, w] = s
            rob[F_COS, i, w] = c
    for i in range(rob.shape[1]):
        goal_start(rob, lane, i, consts[C_GOAL_X], consts[C_GOAL_Y], tmp)
        neighbour_sums(rob, lane, d2, dist, i, tmp, rank)
        cast_ir_lanes(rob, d2, i, radius, shapes.ir_cos, shapes.ir_sin, trigger, side, shapes.cylinders,
                      shapes.boxes, shapes.ir_grid, rays, rel)
        ir_inputs(rays, consts, shapes.ir_left, shapes.ir_front, tmp)
        law(rob, lane, failed, i, consts, shapes.hold_spin, tmp, res)
