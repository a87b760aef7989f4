"""Ray casts and disc pushes of ``world.geometry`` without branches, for the lane kernels (numba, float32, m).

Each is ``geometry``'s function of the same name with its early returns written as selects, so
that a loop over lanes calling it becomes SIMD code; the same operations in float32 (every
argument a float32), except where a comment says otherwise.
"""
from __future__ import annotations

import math

from numba import njit

from flocking_core.trial.lane_math import INF, ONE, TINY, ZERO, select


@njit(cache=True, error_model="numpy", inline="always")
def ray_circle(ox: float, oy: float, dx: float, dy: float, cx: float, cy: float, radius: float) -> float:
    """Distance along the unit ray (o, d) to a circle; 0 if o is inside; inf on a miss."""
    fx = ox - cx
    fy = oy - cy
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - radius * radius
    disc = b * b - c
    hit = select((b > ZERO) | (disc < ZERO), INF, -b - math.sqrt(select(disc < ZERO, ZERO, disc)))
    return select(c <= ZERO, ZERO, hit)


@njit(cache=True, error_model="numpy", inline="always")
def slab(origin: float, direction: float, half: float, t_near: float, t_far: float) -> tuple[float, float]:
    """Clip the ray parameter interval [t_near, t_far] to one slab |origin + t*direction| <= half."""
    flat = abs(direction) < TINY
    inv = ONE / select(flat, ONE, direction)  # one division, two products (geometry divides twice)
    t1 = (-half - origin) * inv
    t2 = (half - origin) * inv
    lo = select(t1 > t2, t2, t1)
    hi = select(t1 > t2, t1, t2)
    outside = (origin < -half) | (origin > half)
    near = select(flat, select(outside, INF, t_near), select(lo > t_near, lo, t_near))
    far = select(flat, select(outside, -INF, t_far), select(hi < t_far, hi, t_far))
    return near, far


@njit(cache=True, error_model="numpy", inline="always")
def ray_box(ox: float, oy: float, dx: float, dy: float, bx: float, by: float, ux: float, uy: float,
            half_len: float, half_thick: float) -> float:
    """Distance along the unit ray (o, d) to an oriented box (slab test); 0 inside; inf on a miss."""
    rx = ox - bx
    ry = oy - by
    t_near, t_far = slab(rx * ux + ry * uy, dx * ux + dy * uy, half_len, -INF, INF)
    t_near, t_far = slab(-rx * uy + ry * ux, -dx * uy + dy * ux, half_thick, t_near, t_far)
    return select((t_near > t_far) | (t_far < ZERO), INF, select(t_near > ZERO, t_near, ZERO))


@njit(cache=True, error_model="numpy", inline="always")
def ray_walls(ox: float, oy: float, dx: float, dy: float, side: float) -> float:
    """Distance along the unit ray (o, d), starting inside the arena, to its walls."""
    tx = select(dx > TINY, (side - ox) / select(dx > TINY, dx, ONE),
                select(dx < -TINY, -ox / select(dx < -TINY, dx, ONE), INF))
    ty = select(dy > TINY, (side - oy) / select(dy > TINY, dy, ONE),
                select(dy < -TINY, -oy / select(dy < -TINY, dy, ONE), INF))
    t = select(ty < tx, ty, tx)
    return select(t > ZERO, t, ZERO)


@njit(cache=True, error_model="numpy", inline="always")
def push_from_cylinder(x: float, y: float, radius: float, cx: float, cy: float,
                       cr: float) -> tuple[float, float]:
    """Move a disc centre (x, y) the least distance out of one cylinder (``push_out_of_obstacles``' rule)."""
    ddx = x - cx
    ddy = y - cy
    reach = radius + cr
    d2 = ddx * ddx + ddy * ddy
    d = math.sqrt(d2)
    tiny = d < TINY
    ddx = select(tiny, ONE, ddx)
    ddy = select(tiny, ZERO, ddy)
    d = select(tiny, ONE, d)
    inside = d2 < reach * reach
    return select(inside, cx + ddx / d * reach, x), select(inside, cy + ddy / d * reach, y)


@njit(cache=True, error_model="numpy", inline="always")
def push_from_box(x: float, y: float, radius: float, bx: float, by: float, ux: float, uy: float,
                  half_len: float, half_thick: float) -> tuple[float, float]:
    """Move a disc centre (x, y) the least distance out of one oriented box (``push_out_of_obstacles``' rule)."""
    rx = x - bx
    ry = y - by
    a = min(max(rx * ux + ry * uy, -half_len), half_len)
    b = min(max(-rx * uy + ry * ux, -half_thick), half_thick)
    qx = bx + a * ux - b * uy
    qy = by + a * uy + b * ux
    ddx = x - qx
    ddy = y - qy
    d2 = ddx * ddx + ddy * ddy
    d = math.sqrt(d2)
    tiny = d < TINY
    across = -rx * uy + ry * ux
    sign = select(across >= ZERO, ONE, -ONE)
    shift = half_thick + radius - abs(across)
    safe = select(tiny, ONE, d)
    nx = select(tiny, x + sign * -uy * shift, qx + ddx / safe * radius)
    ny = select(tiny, y + sign * ux * shift, qy + ddy / safe * radius)
    inside = d2 < radius * radius
    return select(inside, nx, x), select(inside, ny, y)
