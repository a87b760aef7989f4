"""Prioritised planning of every robot's motion in space-time (world frame, metres, plan ticks).

Robots are planned one after another (space-time A*, ``astar``); each avoids the motions of those
planned before it, the start of those not planned yet (held there; only briefly if it sits on this
robot's target), and every target reached, which stays reserved for ever. Orders tried: deepest
target first (farthest from where the robots are); after a robot failed, the robots not planned
yet that start near its obstacle-only path moved before it, or the robot moved to the front; then
seeded random orders. In each, a robot whose start lies near another's target goes before it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flocking_core.lab.astar import space_time_astar
from flocking_core.lab.config import RepositionConfig, RepositionError
from flocking_core.lab.grid import UNREACHABLE, PlanGrid, RobotGraph
from flocking_core.lab.smooth import shortcut_path
from flocking_core.world.geometry import segments_to_boxes
from flocking_core.world.layout import RobotModel

HARD_GAP = 0.019  # m beyond 2 radii that no plan ever goes below
BLOCK_TICKS = 8  # ticks a robot sitting on a higher-priority robot's target is held there
MAX_EXPANSIONS = 500_000  # states one robot's search may expand before this order is dropped


@dataclass(frozen=True)
class Plan:
    """Every robot's reference: ``paths[i, k]`` = (x, y) m at tick k (k * tick_s s); held after ``ends[i]``."""

    paths: np.ndarray  # (n, ticks + 1, 2)
    ends: np.ndarray  # (n,) tick at which each robot rests at its target
    tick_s: float
    order: tuple[int, ...]


def blockers_first(order: tuple[int, ...], starts: np.ndarray, targets: np.ndarray, reach: float) -> tuple[int, ...]:
    """``order`` rearranged so that a robot starting within ``reach`` m of another's target comes first.

    Depth-first: each robot is preceded by the robots that block its target (cycles broken where met).
    """
    gaps = np.hypot(*(targets[:, None, :] - starts[None, :, :]).transpose(2, 0, 1))  # [i, j]: target i, start j
    out: list[int] = []
    seen: set[int] = set()

    def visit(i: int) -> None:
        if i in seen:
            return
        seen.add(i)
        for j in np.flatnonzero(gaps[i] < reach):
            if j != i:
                visit(int(j))
        out.append(i)

    for i in order:
        visit(i)
    return tuple(out)


def separated(points: np.ndarray, gap: float, rounds: int = 20) -> np.ndarray:
    """Points (n, 2) m moved apart pairwise until no two are closer than ``gap`` m (least squares pushes).

    Tracked start poses of robots in contact can overlap by the tracker's noise; planning from them
    would send the robots into each other.
    """
    out = np.array(points, dtype=np.float64)
    for _ in range(rounds):
        delta = out[:, None, :] - out[None, :, :]
        dist = np.hypot(delta[..., 0], delta[..., 1])
        np.fill_diagonal(dist, np.inf)
        short = np.maximum(gap - dist, 0.0)
        if not short.any():
            break
        push = delta / np.maximum(dist, 1e-9)[..., None] * (0.5 * short)[..., None]
        out += push.sum(axis=1)
    return out


def dense_path(graph: RobotGraph, times: np.ndarray, verts: np.ndarray, length: int) -> np.ndarray:
    """Positions (length, 2) at every tick from A*'s arrival ticks and vertices (held at the end)."""
    path = np.empty((length, 2))
    for (t0, t1), (u, v) in zip(zip(times[:-1], times[1:]), zip(verts[:-1], verts[1:])):
        f = (np.arange(t0, t1) - t0)[:, None] / (t1 - t0)
        path[t0:t1] = graph.pos[u] * (1.0 - f) + graph.pos[v] * f
    path[times[-1]:] = graph.pos[verts[-1]]
    return path


class Planner:
    """Plans the reposition of n robots from exact starts to exact targets (x, y)."""

    def __init__(self, grid: PlanGrid, robot: RobotModel, config: RepositionConfig) -> None:
        self.grid = grid
        self.config = config
        self.s_move = 2.0 * robot.radius + config.moving_margin
        self.s_static = 2.0 * robot.radius + config.static_margin
        self.hard_min = 2.0 * robot.radius + HARD_GAP
        self.t_max = int(round(config.horizon_s / grid.tick_s))
        self.orders_tried = 0

    def graphs(self, starts: np.ndarray, targets: np.ndarray, at_target: np.ndarray) -> list[RobotGraph]:
        """Each robot's graph; RepositionError naming a robot that cannot reach its target at all."""
        graphs = []
        for i, (start, target) in enumerate(zip(starts, targets)):
            graph = self.grid.robot_graph(start, target, bool(at_target[i]))
            if graph.heuristic[graph.start] >= UNREACHABLE:
                raise RepositionError(f"robot {i}: no obstacle-free path from ({start[0]:.2f}, {start[1]:.2f}) "
                                      f"to its target ({target[0]:.2f}, {target[1]:.2f})")
            graphs.append(graph)
        return graphs

    def plan(self, starts: np.ndarray, targets: np.ndarray, at_target: np.ndarray) -> Plan:
        """Find a conflict-free plan, trying priority orders; RepositionError when none is found."""
        graphs = self.graphs(starts, targets, at_target)
        n = len(starts)
        depth = -np.hypot(*(targets - starts.mean(axis=0)).T)  # farthest target from the robots first
        reach = self.s_move

        def arrange(order: tuple[int, ...]) -> tuple[int, ...]:
            return blockers_first(order, starts, targets, reach)

        orders = [arrange(tuple(int(i) for i in np.argsort(depth, kind="stable")))]
        near_path = [self._near_path(g, starts) for g in graphs]
        rng = np.random.default_rng(self.config.seed)
        tried: set[tuple[int, ...]] = set()
        failures: dict[int, int] = {}
        while orders and len(tried) < self.config.priority_orders:
            order = orders.pop(0)
            if order in tried:
                continue
            tried.add(order)
            plan, failed = self._plan_order(graphs, starts, order)
            if plan is not None:
                self.orders_tried = len(tried)
                return plan
            failures[failed] = failures.get(failed, 0) + 1
            # Either robots not planned yet were in its way (plan them first) or those before it were.
            in_way = [j for j in order[order.index(failed) + 1:] if near_path[failed][j]]
            orders.append(arrange((*in_way, failed, *(i for i in order if i != failed and i not in in_way))))
            orders.append(arrange((failed, *(i for i in order if i != failed))))
            orders.append(arrange(tuple(int(i) for i in rng.permutation(n))))
        worst = max(failures, key=lambda k: failures[k])
        raise RepositionError(f"no collision-free plan found in {len(tried)} priority orders; robot {worst} "
                              f"could not be planned from ({starts[worst, 0]:.2f}, {starts[worst, 1]:.2f}) to "
                              f"({targets[worst, 0]:.2f}, {targets[worst, 1]:.2f}) in {len(failures)} of them")

    def _near_path(self, graph: RobotGraph, starts: np.ndarray) -> np.ndarray:
        """(n,) True for the robots starting within ``s_move`` + a cell of this robot's obstacle-only path."""
        v, points = graph.start, [graph.pos[graph.start]]
        while v != graph.goal and len(points) <= len(graph.pos):
            nbrs = graph.dst[graph.indptr[v]:graph.indptr[v + 1]]
            costs = graph.ticks[graph.indptr[v]:graph.indptr[v + 1]] + graph.heuristic[nbrs]
            v = int(nbrs[np.argmin(costs)])
            points.append(graph.pos[v])
        path = np.asarray(points)
        gaps = np.hypot(*(starts[:, None, :] - path[None, :, :]).transpose(2, 0, 1)).min(axis=1)
        return gaps < self.s_move + self.grid.cell

    def _plan_order(self, graphs: list[RobotGraph], starts: np.ndarray,
                    order: tuple[int, ...]) -> tuple[Plan | None, int]:
        """Plan robots in ``order``; (plan, -1) or (None, the robot that could not be planned)."""
        n = len(graphs)
        occ = np.repeat(starts[:, None, :], self.t_max + 1, axis=1)
        ends = np.zeros(n, dtype=np.int64)
        planned: set[int] = set()
        for i in order:
            others = np.array([j for j in range(n) if j != i], dtype=np.int64)
            g = graphs[i]
            around = occ[others]  # a copy
            # A robot not planned yet that sits on this one's target is held there only for a while:
            # it will be planned to leave before this one arrives (a swap of places needs that).
            blocking = np.hypot(*(starts[others] - g.pos[g.goal]).T) < self.s_move
            for k in np.flatnonzero(blocking):
                if int(others[k]) not in planned:
                    around[k, BLOCK_TICKS:] = np.nan  # NaN: no occupant (astar)
            times, verts = space_time_astar(g.indptr, g.dst, g.ticks, g.pos, g.heuristic, g.start, g.goal,
                                            around, self.s_move, self.s_static, self.hard_min, self.t_max,
                                            MAX_EXPANSIONS)
            if len(times) == 0:
                return None, i
            occ[i] = dense_path(g, times, verts, self.t_max + 1)
            ends[i] = times[-1]
            planned.add(i)
        self._smooth(occ, ends, order)
        last = int(ends.max())
        return Plan(occ[:, : last + 1].copy(), ends, self.grid.tick_s, order), -1

    def _smooth(self, occ: np.ndarray, ends: np.ndarray, order: tuple[int, ...]) -> None:
        """Shortcut every robot's path in place (``smooth``), each against the others' latest paths."""
        world = self.grid.world
        boxes = segments_to_boxes(world.segments)
        n = len(occ)
        for i in order:
            others = np.array([j for j in range(n) if j != i], dtype=np.int64)
            path = occ[i].copy()
            shortcut_path(path, int(ends[i]), np.ascontiguousarray(occ[others]), self.s_move, self.s_static,
                          self.hard_min, self.grid.transit_clearance, world.arena_side, world.cylinders, boxes)
            occ[i] = path
