"""One cycle of many trials side by side: the lane kernels' sensing, control law, motion and contacts (numba).

A block holds W trials of one world, one per lane; every per-robot quantity is an (n, W) row of
``rob`` (fields ``F_*``), every per-trial one a (W,) row of ``lane`` (fields ``L_*``), so each
loop over lanes is straight-line arithmetic that LLVM runs as SIMD instructions. The rules are
those of ``trial.kernel.simulate_trial`` for each lane (the same neighbours, IR casts, LD law,
avoidance, motion and contact rounds; docs/SCALE.md), with the differences that make them
vectorise: float32 state and arithmetic (sixteen lanes an AVX-512 register; positions to ~0.5 um,
headings to ~0.3 urad), ``lane_math``'s polynomial sine, cosine and atan2, the neighbour sum in
index order instead of nearest first, 1/N multiplied instead of divided. Trials are therefore not
bit-identical to the exact engine's; they agree in distribution (tests/test_lane_engine.py).
Path lengths and spreads are summed in float64.
Obstacles and robots out of a lane's IR or contact reach are still cast at or tested (their
results are culled by the clamp or the overlap test), so lanes need no masks of their own.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flocking_core.trial.lane_geometry import ray_box, ray_circle, ray_walls
from flocking_core.trial.lane_math import HALF, INF, ONE, TWO, ZERO, select
from flocking_core.world.geometry import grid_mask, obstacle_bit

# Rows of ``rob`` (n, W each, float32): pose, heading cos/sin, controller state, wheel speeds, pose before the motion.
(F_X, F_Y, F_H, F_COS, F_SIN, F_PX, F_PY, F_PH, F_CX, F_CY, F_HAS, F_SPIN, F_LEFT, F_RIGHT, F_BX,
 F_BY) = range(16)
ROB_FIELDS = 16
# Rows of ``lane`` (W each, float32): the LD parameters, 1/N, M^2, the controller.
L_V, L_N, L_INV_N, L_C, L_M, L_M2, L_K0, L_K1, L_K2, L_P, L_BOIDS, L_CENTRING = range(12)
LANE_FIELDS = 12
# Rows of the (T, W) scratch: goal bearing, CoM sums, heading sums, avoidance inputs, neighbour ranks.
T_GX, T_GY, T_COMX, T_COMY, T_HX, T_HY, T_NL, T_NR, T_FRONT, T_RANK = range(10)
SCRATCH_FIELDS = 10
# Rows of the (5, S, W) ray scratch: direction, rim origin, best hit of each IR sensor.
RAY_DX, RAY_DY, RAY_OX, RAY_OY, RAY_BEST = range(5)
REACH_MARGIN = np.float32(1.0 + 1e-5)  # culling tests' reach over the cast range: float32 rounding room


@njit(cache=True, error_model="numpy")
def union_mask(grid: np.ndarray, rob: np.ndarray, i: int) -> int:
    """OR of the proximity-grid masks of robot ``i`` in every lane (the obstacles any lane must test)."""
    mask = 0
    for w in range(rob.shape[2]):
        mask |= grid_mask(grid, rob[F_X, i, w], rob[F_Y, i, w])
    return mask


@njit(cache=True, error_model="numpy")
def spread_and_distances(rob: np.ndarray, failed: np.ndarray, d2: np.ndarray, dist: np.ndarray, total: np.ndarray,
                         working: np.ndarray) -> None:
    """Pairwise squared distances ``d2``, distances and their inverses ``dist`` (2, n, n, W); spreads into ``total``.

    ``total[w]`` is lane w's spread of its working robots (``task.mean_working_distance``).
    """
    n, lanes = rob.shape[1], rob.shape[2]
    total[:] = ZERO
    working[:] = ZERO
    for i in range(n):
        for w in range(lanes):
            working[w] += select(failed[i, w], ZERO, ONE)
            d2[i, i, w] = ZERO
        for j in range(i + 1, n):
            for w in range(lanes):
                ddx = rob[F_X, j, w] - rob[F_X, i, w]
                ddy = rob[F_Y, j, w] - rob[F_Y, i, w]
                d2[i, j, w] = ddx * ddx + ddy * ddy
            for w in range(lanes):
                d2[j, i, w] = d2[i, j, w]
                r = math.sqrt(d2[i, j, w])
                dist[0, i, j, w] = r
                dist[0, j, i, w] = r
                inv = ONE / r
                dist[1, i, j, w] = inv
                dist[1, j, i, w] = inv
            for w in range(lanes):
                both = not (failed[i, w] or failed[j, w])
                total[w] += select(both, dist[0, i, j, w], ZERO)
    for w in range(lanes):
        pairs = working[w] * (working[w] - ONE) * HALF
        total[w] = select(pairs > ZERO, total[w] / select(pairs > ZERO, pairs, ONE), ZERO)


@njit(cache=True, error_model="numpy")
def neighbour_sums(rob: np.ndarray, lane: np.ndarray, d2: np.ndarray, dist: np.ndarray, i: int, tmp: np.ndarray,
                   rank: np.ndarray) -> None:
    """CoM (eq. 2) and heading sums of robot ``i`` from its N nearest neighbours within M, every lane, into ``tmp``.

    A neighbour j is used if it is within M and fewer than N others are nearer (ties by index);
    ``rank`` (n, W) is scratch.
    """
    n, lanes = rob.shape[1], rob.shape[2]
    rank[:, :] = ZERO
    for j in range(n):
        for k in range(j + 1, n):
            if k == i or j == i:
                continue
            for w in range(lanes):
                k_first = d2[i, k, w] < d2[i, j, w]  # k before j (j first on a tie: j < k)
                rank[j, w] += select(k_first, ONE, ZERO)
                rank[k, w] += select(k_first, ZERO, ONE)
    for j in range(n):
        if j == i:
            continue
        for w in range(lanes):
            use = (d2[i, j, w] <= lane[L_M2, w]) & (rank[j, w] < lane[L_N, w])
            c, s = rob[F_COS, i, w], rob[F_SIN, i, w]
            wx = rob[F_X, j, w] - rob[F_X, i, w]
            wy = rob[F_Y, j, w] - rob[F_Y, i, w]
            weight = select(use, (dist[0, i, j, w] - lane[L_C, w]) * lane[L_INV_N, w] * dist[1, i, j, w], ZERO)
            tmp[T_COMX, w] += weight * (c * wx + s * wy)
            tmp[T_COMY, w] += weight * (-s * wx + c * wy)
            cj, sj = rob[F_COS, j, w], rob[F_SIN, j, w]
            tmp[T_HX, w] += select(use, cj * c + sj * s, ZERO)
            tmp[T_HY, w] += select(use, sj * c - cj * s, ZERO)


@njit(cache=True, error_model="numpy", inline="always")
def circle_within(ox: float, oy: float, dx: float, dy: float, cx: float, cy: float, radius: float,
                  reach: float) -> bool:
    """Tell, without a square root, whether the unit ray (o, d) meets the circle within ``reach`` (or starts in it)."""
    fx = ox - cx
    fy = oy - cy
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - radius * radius
    disc = b * b - c
    gap = -b - reach  # hit -b - sqrt(disc) < reach  <=>  sqrt(disc) > gap
    return (c <= ZERO) | ((b <= ZERO) & (disc >= ZERO) & ((gap < ZERO) | (disc > gap * gap)))


@njit(cache=True, error_model="numpy")
def cast_ir_lanes(rob: np.ndarray, d2: np.ndarray, i: int, radius: float, ir_cos: np.ndarray, ir_sin: np.ndarray,
                  cast_range: float, side: float, cylinders: np.ndarray, boxes: np.ndarray, grid: np.ndarray,
                  rays: np.ndarray, rel: np.ndarray) -> None:
    """Best hit (m from the rim, before the clamp) of each IR ray of robot ``i`` in every lane, into ``rays``.

    A hit farther than ``cast_range`` reads as nothing after the clamp, so a target that no lane's
    ray meets within it (tested without square roots or divisions, with a float32 rounding margin)
    is not cast at. Every argument is float32; ``rel`` (2, W): scratch.
    """
    lanes = rob.shape[2]
    reach = cast_range * REACH_MARGIN
    for k in range(ir_cos.shape[0]):
        wall = False
        ck, sk = ir_cos[k], ir_sin[k]
        for w in range(lanes):
            c, s = rob[F_COS, i, w], rob[F_SIN, i, w]
            dx = c * ck - s * sk
            dy = s * ck + c * sk
            ox = rob[F_X, i, w] + radius * dx
            oy = rob[F_Y, i, w] + radius * dy
            rays[RAY_DX, k, w], rays[RAY_DY, k, w], rays[RAY_OX, k, w], rays[RAY_OY, k, w] = dx, dy, ox, oy
            rays[RAY_BEST, k, w] = INF
            ex = ox + reach * dx
            ey = oy + reach * dy
            wall |= (ex < ZERO) | (ex > side) | (ey < ZERO) | (ey > side)
        if wall:
            for w in range(lanes):
                rays[RAY_BEST, k, w] = ray_walls(rays[RAY_OX, k, w], rays[RAY_OY, k, w], rays[RAY_DX, k, w],
                                                 rays[RAY_DY, k, w], side)
    cast_robots(rob, d2, i, radius, ir_cos, ir_sin, cast_range, rays, rel)
    mask = union_mask(grid, rob, i)
    n_cyl = cylinders.shape[0]
    box_reach2 = (radius + reach) * (radius + reach)
    for q in range(n_cyl):
        if mask & obstacle_bit(q):
            for k in range(ir_cos.shape[0]):
                cast_cylinder(rays, k, cylinders[q, 0], cylinders[q, 1], cylinders[q, 2], reach)
    for b in range(boxes.shape[0]):
        if mask & obstacle_bit(n_cyl + b):
            bx, by, ux, uy = boxes[b, 0], boxes[b, 1], boxes[b, 2], boxes[b, 3]
            half_len, half_thick = boxes[b, 4], boxes[b, 5]
            near = False
            for w in range(lanes):  # the box within the rays' reach of the centre: radius + cast_range
                rx, ry = rob[F_X, i, w] - bx, rob[F_Y, i, w] - by
                along = max(abs(rx * ux + ry * uy) - half_len, ZERO)
                across = max(abs(-rx * uy + ry * ux) - half_thick, ZERO)
                near |= along * along + across * across < box_reach2
            for k in range(ir_cos.shape[0] if near else 0):
                for w in range(lanes):
                    hit = ray_box(rays[RAY_OX, k, w], rays[RAY_OY, k, w], rays[RAY_DX, k, w], rays[RAY_DY, k, w],
                                  bx, by, ux, uy, half_len, half_thick)
                    rays[RAY_BEST, k, w] = min(rays[RAY_BEST, k, w], hit)


@njit(cache=True, error_model="numpy", inline="always")
def cast_cylinder(rays: np.ndarray, k: int, cx: float, cy: float, radius: float, reach: float) -> None:
    """Lower ray k's best hits to a circle at (cx, cy) (a cylinder), if any lane meets it within ``reach``."""
    lanes = rays.shape[2]
    near = False
    for w in range(lanes):
        near |= circle_within(rays[RAY_OX, k, w], rays[RAY_OY, k, w], rays[RAY_DX, k, w], rays[RAY_DY, k, w],
                              cx, cy, radius, reach)
    if near:
        for w in range(lanes):
            hit = ray_circle(rays[RAY_OX, k, w], rays[RAY_OY, k, w], rays[RAY_DX, k, w], rays[RAY_DY, k, w],
                             cx, cy, radius)
            rays[RAY_BEST, k, w] = min(rays[RAY_BEST, k, w], hit)


@njit(cache=True, error_model="numpy", inline="always")
def cast_robots(rob: np.ndarray, d2: np.ndarray, i: int, radius: float, ir_cos: np.ndarray, ir_sin: np.ndarray,
                cast_range: float, rays: np.ndarray, rel: np.ndarray) -> None:
    """Lower robot ``i``'s best hits to the other robots' discs, in every lane; ``rel`` (2, W): scratch.

    ``ray_circle`` in the robot's frame: with the other disc at (u, v) and a ray of direction
    (cos a, sin a) from the rim point radius * (cos a, sin a), p = u cos a + v sin a gives
    b = radius - p, c = d^2 - 2 radius p and b^2 - c = radius^2 - d^2 + p^2.
    """
    n, lanes = rob.shape[1], rob.shape[2]
    robot_reach2 = (TWO * radius + cast_range * REACH_MARGIN) * (TWO * radius + cast_range * REACH_MARGIN)
    r2 = radius * radius
    diameter = TWO * radius
    for j in range(n):
        near = False
        for w in range(lanes):
            near |= d2[i, j, w] < robot_reach2
        if j == i or not near:
            continue
        for w in range(lanes):
            c, s = rob[F_COS, i, w], rob[F_SIN, i, w]
            wx = rob[F_X, j, w] - rob[F_X, i, w]
            wy = rob[F_Y, j, w] - rob[F_Y, i, w]
            rel[0, w] = c * wx + s * wy
            rel[1, w] = -s * wx + c * wy
        for k in range(ir_cos.shape[0]):
            ck, sk = ir_cos[k], ir_sin[k]
            for w in range(lanes):
                dd = d2[i, j, w]
                p = rel[0, w] * ck + rel[1, w] * sk
                disc = r2 - dd + p * p
                hit = select((p < radius) | (disc < ZERO), INF, p - radius - math.sqrt(select(disc < ZERO, ZERO, disc)))
                hit = select(dd - diameter * p <= ZERO, ZERO, hit)
                rays[RAY_BEST, k, w] = min(rays[RAY_BEST, k, w], hit)
