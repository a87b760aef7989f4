"""Space-time A* for one robot among robots whose motions are already fixed (numba, metres, ticks).

A state is (tick, vertex); an edge of k ticks or a one-tick wait leads from (t, u) to (t + k, v).
Each tick of a move is checked against every occupant (robot already planned, or not yet planned
and held at its start): over the tick both move linearly, and their smallest distance must be at
least ``thr = min(req, d_before)`` where ``req`` is ``s_move`` when both move and ``s_static``
otherwise, and ``d_before`` their distance at the tick's start (a pair that starts closer may only
part). Against a resting occupant at b, ``thr`` drops to no less than |target - b| (the robot may
come as near b as its own target lies), and a resting robot at p lets a moving occupant come as near
as |occupant's final position - p|; both never below ``hard_min``. Because the arrival time is the
cost, every path to a state has the same cost, so the first discovery of a state is final. The
target is accepted only at a tick from which resting there is valid until the horizon.
"""
from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit

EPS = 1e-9
NEAR = 0.35  # m: the exceptions for close pairs hold only this near a start or a target


@njit(cache=True, error_model="numpy", inline="always")
def _near(x: float, y: float, px: float, py: float) -> bool:
    """Tell whether (x, y) is within ``NEAR`` m of (px, py)."""
    return (x - px) * (x - px) + (y - py) * (y - py) < NEAR * NEAR


@njit(cache=True, error_model="numpy", nogil=True)
def tick_ok(p0x: float, p0y: float, p1x: float, p1y: float, t: int, occ: np.ndarray, ends: np.ndarray,
            s_move: float, s_static: float, hard_min: float) -> bool:
    """Tell whether moving p0 -> p1 over tick t -> t + 1 keeps its distance from every occupant.

    ``ends`` = (start x, start y, target x, target y) of the robot moving.
    """
    last = occ.shape[1] - 1
    ta = min(t, last)
    tb = min(t + 1, last)
    moving = abs(p1x - p0x) + abs(p1y - p0y) > EPS
    for o in range(occ.shape[0]):
        ax, ay = occ[o, ta, 0], occ[o, ta, 1]
        bx, by = occ[o, tb, 0], occ[o, tb, 1]
        other_moving = abs(bx - ax) + abs(by - ay) > EPS
        r0x, r0y = p0x - ax, p0y - ay
        d_before = math.sqrt(r0x * r0x + r0y * r0y)
        if d_before > s_move + 0.5:
            continue
        thr = s_move if (moving and other_moving) else s_static
        if _near(p0x, p0y, ends[0], ends[1]) or _near(ax, ay, occ[o, 0, 0], occ[o, 0, 1]):
            thr = min(thr, d_before)  # near a start: a pair that starts close may only part
        if not other_moving and _near(p0x, p0y, ends[2], ends[3]):
            thr = min(thr, max(hard_min, math.hypot(ends[2] - bx, ends[3] - by)))
        if not moving and _near(ax, ay, occ[o, last, 0], occ[o, last, 1]):
            thr = min(thr, max(hard_min, math.hypot(occ[o, last, 0] - p0x, occ[o, last, 1] - p0y)))
        wx, wy = (p1x - bx) - r0x, (p1y - by) - r0y
        ww = wx * wx + wy * wy
        s = 0.0 if ww < EPS else min(max(-(r0x * wx + r0y * wy) / ww, 0.0), 1.0)
        dx, dy = r0x + s * wx, r0y + s * wy
        if dx * dx + dy * dy < (thr - EPS) * (thr - EPS):
            return False
    return True


@njit(cache=True, error_model="numpy", nogil=True)
def _move_ok(pos: np.ndarray, u: int, v: int, k: int, t: int, occ: np.ndarray, ends: np.ndarray,
             s_move: float, s_static: float, hard_min: float) -> bool:
    """Tell whether the k-tick move u -> v starting at tick t is valid at every tick."""
    for j in range(k):
        f0 = j / k
        f1 = (j + 1) / k
        p0x = pos[u, 0] + (pos[v, 0] - pos[u, 0]) * f0
        p0y = pos[u, 1] + (pos[v, 1] - pos[u, 1]) * f0
        p1x = pos[u, 0] + (pos[v, 0] - pos[u, 0]) * f1
        p1y = pos[u, 1] + (pos[v, 1] - pos[u, 1]) * f1
        if not tick_ok(p0x, p0y, p1x, p1y, t + j, occ, ends, s_move, s_static, hard_min):
            return False
    return True


@njit(cache=True, error_model="numpy", nogil=True)
def _rest_suffix(pos: np.ndarray, goal: int, ends: np.ndarray, occ: np.ndarray, s_move: float, s_static: float,
                 hard_min: float, t_max: int) -> np.ndarray:
    """suffix[t]: resting at the target is valid from tick t to the horizon."""
    suffix = np.zeros(t_max + 1, dtype=np.bool_)
    target = pos[goal]
    ok = True
    suffix[t_max] = True
    for t in range(t_max - 1, -1, -1):
        ok = ok and tick_ok(target[0], target[1], target[0], target[1], t, occ, ends, s_move, s_static, hard_min)
        suffix[t] = ok
    return suffix


@njit(cache=True, error_model="numpy", nogil=True)
def space_time_astar(indptr: np.ndarray, dst: np.ndarray, ticks: np.ndarray, pos: np.ndarray, h: np.ndarray,
                     start: int, goal: int, occ: np.ndarray, s_move: float, s_static: float, hard_min: float,
                     t_max: int, max_expansions: int) -> tuple[np.ndarray, np.ndarray]:
    """Earliest plan from ``start`` at tick 0 to rest at ``goal``: (arrival ticks, vertices), empty if none.

    ``occ`` (m, T + 1, 2): occupant positions per tick (held at the last one after T; NaN where an
    occupant is absent: every comparison with NaN is false, so it conflicts with nothing). The
    search gives up (empty) after ``max_expansions`` states.
    """
    n_vertices = pos.shape[0]
    ends = np.array([pos[start, 0], pos[start, 1], pos[goal, 0], pos[goal, 1]])
    suffix = _rest_suffix(pos, goal, ends, occ, s_move, s_static, hard_min, t_max)
    parent = np.full((t_max + 1, n_vertices), -1, dtype=np.int32)
    back = np.zeros((t_max + 1, n_vertices), dtype=np.int8)
    parent[0, start] = start
    heap = [(h[start], 0, start)]
    found_t = -1
    expansions = 0
    while heap and expansions < max_expansions:
        expansions += 1
        _, neg_t, u = heapq.heappop(heap)
        t = -neg_t
        if u == goal and suffix[t]:
            found_t = t
            break
        if t + 1 <= t_max and parent[t + 1, u] < 0 and _move_ok(pos, u, u, 1, t, occ, ends, s_move, s_static,
                                                                  hard_min):
            parent[t + 1, u] = u
            back[t + 1, u] = 1
            heapq.heappush(heap, (t + 1 + h[u], -(t + 1), u))
        for e in range(indptr[u], indptr[u + 1]):
            v = dst[e]
            k = ticks[e]
            if h[v] >= 1 << 60 or t + k > t_max or parent[t + k, v] >= 0:
                continue
            if _move_ok(pos, u, v, k, t, occ, ends, s_move, s_static, hard_min):
                parent[t + k, v] = u
                back[t + k, v] = k
                heapq.heappush(heap, (t + k + h[v], -(t + k), v))
    if found_t < 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    times = [found_t]
    verts = [goal]
    t, v = found_t, goal
    while t > 0:
        u = parent[t, v]
        t -= back[t, v]
        v = u
        times.append(t)
        verts.append(v)
    return np.array(times[::-1], dtype=np.int64), np.array(verts[::-1], dtype=np.int64)
