"""The planning grid: free cells, their 8-connected edges in plan ticks, and true-distance heuristics.

World frame (REP-103), metres. Cell (ix, iy) has its centre at ((ix + 0.5) cell, (iy + 0.5) cell).
A cell is free when a robot centred there keeps ``radius + obstacle_margin`` from every cylinder,
barrier box and arena wall. An edge takes a whole number of plan ticks (a tick is the time to cover
half a cell at the plan speed: 2 ticks straight, 3 diagonal). A robot's own graph adds two vertices,
its exact start (index C) and its exact target (C + 1), joined to the free cells near them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from flocking_core.world.geometry import segments_to_boxes
from flocking_core.world.layout import RobotModel, World

CONNECT_RADIUS = 0.22  # m: an exact start or target is joined to free cells this close
UNREACHABLE = np.iinfo(np.int64).max // 4


def clearance(world: World, points: np.ndarray) -> np.ndarray:
    """Distance (m) from each point (k, 2) to the nearest cylinder, barrier box or wall; negative inside."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    x, y = points[:, 0], points[:, 1]
    side = world.arena_side
    best = np.minimum(np.minimum(x, y), np.minimum(side - x, side - y))
    for cx, cy, radius in world.cylinders:
        best = np.minimum(best, np.hypot(x - cx, y - cy) - radius)
    for box in segments_to_boxes(world.segments):
        rx, ry = x - box[0], y - box[1]
        along = np.abs(rx * box[2] + ry * box[3]) - box[4]
        across = np.abs(-rx * box[3] + ry * box[2]) - box[5]
        outside = np.hypot(np.maximum(along, 0.0), np.maximum(across, 0.0))
        best = np.minimum(best, outside + np.minimum(np.maximum(along, across), 0.0))
    return best


def segment_clearance(world: World, p0: np.ndarray, p1: np.ndarray, samples: int = 9) -> float:
    """Smallest clearance (m) along the straight segment p0 -> p1, sampled."""
    s = np.linspace(0.0, 1.0, samples)[:, None]
    return float(clearance(world, p0[None, :] * (1.0 - s) + p1[None, :] * s).min())


@dataclass(frozen=True)
class RobotGraph:
    """One robot's plan graph in CSR form: vertices are the grid cells, then start, then target."""

    indptr: np.ndarray  # (V + 1,) int64
    dst: np.ndarray  # (E,) int64
    ticks: np.ndarray  # (E,) int64, plan ticks the edge takes
    pos: np.ndarray  # (V, 2) vertex positions, m
    heuristic: np.ndarray  # (V,) int64 ticks to the target along the graph (UNREACHABLE if none)
    start: int
    goal: int


class PlanGrid:
    """Free cells and edges of a world for one robot model (see the module doc)."""

    def __init__(self, world: World, robot: RobotModel, cell: float, obstacle_margin: float,
                 plan_speed: float) -> None:
        self.world = world
        self.radius = robot.radius
        self.cell = cell
        self.tick_s = 0.5 * cell / plan_speed
        self.step_m = 0.5 * cell  # distance covered per tick
        self.cells = int(math.floor(world.arena_side / cell))
        idx = np.arange(self.cells)
        cx, cy = np.meshgrid((idx + 0.5) * cell, (idx + 0.5) * cell, indexing="ij")
        self.centres = np.stack([cx.ravel(), cy.ravel()], axis=1)
        self.transit_clearance = robot.radius + obstacle_margin
        self.free = clearance(world, self.centres) >= self.transit_clearance
        self._edges = self._cell_edges()

    def _cell_edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(src, dst, ticks) of every edge between free neighbouring cells (both directions)."""
        n = self.cells
        srcs, dsts, ticks = [], [], []
        ix, iy = np.divmod(np.arange(n * n), n)
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                if dx == 0 and dy == 0:
                    continue
                jx, jy = ix + dx, iy + dy
                inside = (jx >= 0) & (jy >= 0) & (jx < n) & (jy < n)
                src = np.flatnonzero(inside)
                dst = jx[inside] * n + jy[inside]
                ok = self.free[src] & self.free[dst]
                src, dst = src[ok], dst[ok]
                mid = 0.5 * (self.centres[src] + self.centres[dst])
                ok = clearance(self.world, mid) >= self.transit_clearance - 0.25 * self.cell
                srcs.append(src[ok])
                dsts.append(dst[ok])
                ticks.append(np.full(int(ok.sum()), 3 if dx and dy else 2))
        return np.concatenate(srcs), np.concatenate(dsts), np.concatenate(ticks)

    def _links(self, point: np.ndarray, vertex: int) -> tuple[list[int], list[int], list[int]]:
        """Edges both ways between an exact point (vertex index) and the free cells near it."""
        near = np.flatnonzero(self.free & (np.hypot(*(self.centres - point).T) <= CONNECT_RADIUS))
        own = float(clearance(self.world, point[None, :])[0])
        need = min(self.transit_clearance, own) - 1e-6
        src: list[int] = []
        dst: list[int] = []
        ticks: list[int] = []
        for c in near:
            if segment_clearance(self.world, point, self.centres[c]) < need:
                continue
            k = self.edge_ticks(float(np.hypot(*(self.centres[c] - point))))
            src += [vertex, int(c)]
            dst += [int(c), vertex]
            ticks += [k, k]
        return src, dst, ticks

    def edge_ticks(self, length: float) -> int:
        """Whole plan ticks (>= 1) to cover ``length`` m at the plan speed."""
        return max(1, int(math.ceil(length / self.step_m - 1e-9)))

    def robot_graph(self, start: np.ndarray, target: np.ndarray, at_target: bool) -> RobotGraph:
        """Build the graph of a robot from exact ``start`` to exact ``target`` (x, y); ``at_target``: starts there."""
        c = self.cells * self.cells
        s_vertex, g_vertex = c, c + 1
        src, dst, ticks = (list(a) for a in self._edges)
        for point, vertex in ((start, s_vertex), (target, g_vertex)):
            more = self._links(point, vertex)
            src += more[0]
            dst += more[1]
            ticks += more[2]
        gap = float(np.hypot(*(target - start)))
        if gap <= CONNECT_RADIUS and segment_clearance(self.world, start, target) >= self.radius - 1e-3:
            k = self.edge_ticks(gap)
            src += [s_vertex, g_vertex]
            dst += [g_vertex, s_vertex]
            ticks += [k, k]
        src_a, dst_a, ticks_a = (np.asarray(a, dtype=np.int64) for a in (src, dst, ticks))
        order = np.argsort(src_a, kind="stable")
        src_a, dst_a, ticks_a = src_a[order], dst_a[order], ticks_a[order]
        indptr = np.searchsorted(src_a, np.arange(c + 3)).astype(np.int64)
        matrix = csr_matrix((ticks_a.astype(np.float64), dst_a, indptr), shape=(c + 2, c + 2))
        dist = dijkstra(matrix, directed=True, indices=g_vertex, min_only=True)  # the graph is symmetric
        heuristic = np.where(np.isfinite(dist), np.round(np.nan_to_num(dist, posinf=0.0)), UNREACHABLE)
        pos = np.vstack([self.centres, start[None, :], target[None, :]])
        return RobotGraph(indptr, dst_a, ticks_a, pos, heuristic.astype(np.int64),
                          g_vertex if at_target else s_vertex, g_vertex)
