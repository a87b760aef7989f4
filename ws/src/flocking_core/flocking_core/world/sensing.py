"""Sensor emulation, shared by the batch engine and the simulator node (numba, one robot at a time).

- range/bearing: every other robot (failed ones included) within ``sensor_range``, nearest first;
  bearings are returned as unit vectors in the robot frame (x forward, y left), which avoids
  trigonometry per neighbour; optional Gaussian noise on range (m) and bearing (rad).
- goal bearing: unit vector in the robot frame towards the centre of the goal area B.
- IR: four rays from the robot's rim against walls, cylinders, barrier boxes and other robots;
  distance from the rim in m, clamped to [min_range, max_range].
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flocking_core.ld.params import PARAM_BOUNDS
from flocking_core.ld.robot import RobotModel
from flocking_core.rng import STREAM_BEARING_NOISE, STREAM_RANGE_NOISE, normal
from flocking_core.world.geometry import (
    INF,
    WALL_BIT,
    build_proximity_grid,
    grid_mask,
    obstacle_bit,
    ray_box,
    ray_circle,
    ray_walls,
    segments_to_boxes,
)
from flocking_core.world.layout import World

MAX_ROBOTS = 1024  # noise counters are laid out per (step, robot, slot) with this stride
SENSOR_RANGE = PARAM_BOUNDS["M"][1]  # m: the emulated range/bearing sensor's physical reach (the largest M)


@njit(cache=True, error_model="numpy", inline="always")
def pairwise_d2(px: np.ndarray, py: np.ndarray, d2: np.ndarray) -> None:
    """Squared distances between all robot centres (m^2), written into the (n, n) array ``d2``."""
    n = px.shape[0]
    for i in range(n):
        d2[i, i] = 0.0
        for j in range(i + 1, n):
            ddx = px[j] - px[i]
            ddy = py[j] - py[i]
            value = ddx * ddx + ddy * ddy
            d2[i, j] = value
            d2[j, i] = value


@njit(cache=True, error_model="numpy")
def sense_neighbours(i: int, px: np.ndarray, py: np.ndarray, cos_h: np.ndarray, sin_h: np.ndarray,
                     d2: np.ndarray, sensor_range: float, limit: int,
                     range_noise: float, bearing_noise: float, seed: int, step: int,
                     order: np.ndarray, ranges: np.ndarray, bear_x: np.ndarray, bear_y: np.ndarray) -> int:
    """Range (m) and bearing unit vector (robot frame) of the nearest others of robot ``i``.

    Fills the first ``k = min(limit, visible)`` entries of ``order`` (robot indices), ``ranges``,
    ``bear_x``, ``bear_y``, nearest first (ties by index), and returns k.
    """
    n = px.shape[0]
    range2 = sensor_range * sensor_range
    count = 0
    for j in range(n):
        dj = d2[i, j]
        if j == i or dj > range2:
            continue
        # insertion sort by squared distance (kept in `ranges` meanwhile), at most `limit` entries
        slot = count
        while slot > 0 and ranges[slot - 1] > dj:
            if slot < limit:
                order[slot] = order[slot - 1]
                ranges[slot] = ranges[slot - 1]
            slot -= 1
        if slot < limit:
            order[slot] = j
            ranges[slot] = dj
        if count < limit:
            count += 1
    neighbour_bearings(i, px, py, cos_h, sin_h, count, range_noise, bearing_noise, seed, step, order, ranges,
                       bear_x, bear_y)
    return count


@njit(cache=True, error_model="numpy", inline="always")
def noise_counter(n: int, step: int, i: int, slot: int) -> int:
    """Return the noise draw counter of (step, robot i, neighbour slot) in a swarm of ``n`` robots.

    Up to MAX_ROBOTS robots: (step * MAX_ROBOTS + i) * MAX_ROBOTS + slot (the first layout, kept so
    that every seed keeps its trial); above: step << 40 | i << 20 | slot (up to 2^20 robots, 2^22 steps).
    """
    if n <= MAX_ROBOTS:
        return (step * MAX_ROBOTS + i) * MAX_ROBOTS + slot
    return (step << 40) | (i << 20) | slot


@njit(cache=True, error_model="numpy", inline="always")
def neighbour_bearings(i: int, px: np.ndarray, py: np.ndarray, cos_h: np.ndarray, sin_h: np.ndarray, count: int,
                       range_noise: float, bearing_noise: float, seed: int, step: int, order: np.ndarray,
                       ranges: np.ndarray, bear_x: np.ndarray, bear_y: np.ndarray) -> None:
    """Turn the first ``count`` squared ranges (m^2) of robot ``i``'s neighbours ``order`` into range and bearing."""
    c = cos_h[i]
    s = sin_h[i]
    for slot in range(count):
        j = order[slot]
        r = math.sqrt(ranges[slot])
        wx = px[j] - px[i]
        wy = py[j] - py[i]
        bx = (c * wx + s * wy) / r
        by = (-s * wx + c * wy) / r
        if range_noise > 0.0 or bearing_noise > 0.0:
            counter = noise_counter(px.shape[0], step, i, slot)
            r = max(r + range_noise * normal(seed, STREAM_RANGE_NOISE, counter), 0.0)
            if bearing_noise > 0.0:
                delta = bearing_noise * normal(seed, STREAM_BEARING_NOISE, counter)
                cd = math.cos(delta)
                sd = math.sin(delta)
                bx, by = cd * bx - sd * by, sd * bx + cd * by
        ranges[slot] = r
        bear_x[slot] = bx
        bear_y[slot] = by


@njit(cache=True, error_model="numpy", inline="always")
def goal_vector(x: float, y: float, c: float, s: float, goal_x: float, goal_y: float) -> tuple[float, float]:
    """Return the unit vector (robot frame) towards the goal point; (0, 0) when standing on it."""
    wx = goal_x - x
    wy = goal_y - y
    d = math.sqrt(wx * wx + wy * wy)
    if d < 1e-12:
        return 0.0, 0.0
    return (c * wx + s * wy) / d, (-s * wx + c * wy) / d


@njit(cache=True, error_model="numpy")
def cast_ir(i: int, px: np.ndarray, py: np.ndarray, cos_h: np.ndarray, sin_h: np.ndarray, d2: np.ndarray,
            radius: float, ir_cos: np.ndarray, ir_sin: np.ndarray, cast_range: float,
            min_range: float, max_range: float, side: float,
            cylinders: np.ndarray, boxes: np.ndarray, grid: np.ndarray, out: np.ndarray) -> None:
    """IR readings of robot ``i`` (m from its rim) into ``out``; max_range where nothing is within cast_range.

    ``grid`` is a proximity grid built with reach >= radius + cast_range: obstacles it does not
    list, and robots farther than that, are culled before any ray is cast.
    """
    x = px[i]
    y = py[i]
    n_sensors = ir_cos.shape[0]
    for k in range(n_sensors):
        out[k] = max_range
    mask = grid_mask(grid, x, y)
    robot_reach2 = (2.0 * radius + cast_range) ** 2
    near_robot = False
    for j in range(px.shape[0]):
        near_robot |= j != i and d2[i, j] < robot_reach2
    if mask == 0 and not near_robot:
        return
    c = cos_h[i]
    s = sin_h[i]
    ir_walls(x, y, c, s, mask, radius, ir_cos, ir_sin, side, out)
    if near_robot:
        for j in range(px.shape[0]):
            if j != i and d2[i, j] < robot_reach2:
                ir_robot(x, y, c, s, radius, ir_cos, ir_sin, px[j], py[j], out)
    ir_obstacles(x, y, c, s, mask, radius, ir_cos, ir_sin, cylinders, boxes, out)
    ir_clamp(cast_range, min_range, max_range, out)


@njit(cache=True, error_model="numpy", inline="always")
def ir_walls(x: float, y: float, c: float, s: float, mask: int, radius: float, ir_cos: np.ndarray,
             ir_sin: np.ndarray, side: float, out: np.ndarray) -> None:
    """Start the casts of a robot at (x, y) heading (c, s): out[k] = the ray's distance to the walls, or inf."""
    for k in range(ir_cos.shape[0]):
        out[k] = INF
        if mask & (1 << WALL_BIT):
            dx, dy, ox, oy = _ray(x, y, c, s, radius, ir_cos[k], ir_sin[k])
            out[k] = ray_walls(ox, oy, dx, dy, side)


@njit(cache=True, error_model="numpy", inline="always")
def ir_robot(x: float, y: float, c: float, s: float, radius: float, ir_cos: np.ndarray, ir_sin: np.ndarray,
             qx: float, qy: float, out: np.ndarray) -> None:
    """Lower each ray's best hit ``out[k]`` (m) to its distance to another robot's disc at (qx, qy)."""
    for k in range(ir_cos.shape[0]):
        dx, dy, ox, oy = _ray(x, y, c, s, radius, ir_cos[k], ir_sin[k])
        out[k] = min(out[k], ray_circle(ox, oy, dx, dy, qx, qy, radius))


@njit(cache=True, error_model="numpy", inline="always")
def ir_obstacles(x: float, y: float, c: float, s: float, mask: int, radius: float, ir_cos: np.ndarray,
                 ir_sin: np.ndarray, cylinders: np.ndarray, boxes: np.ndarray, out: np.ndarray) -> None:
    """Lower each ray's best hit ``out[k]`` (m) to its distance to the cylinders and boxes that ``mask`` lists."""
    if mask == 0:
        return
    n_cyl = cylinders.shape[0]
    n_sensors = ir_cos.shape[0]
    for q in range(n_cyl):
        if mask & obstacle_bit(q):
            for k in range(n_sensors):
                dx, dy, ox, oy = _ray(x, y, c, s, radius, ir_cos[k], ir_sin[k])
                out[k] = min(out[k], ray_circle(ox, oy, dx, dy, cylinders[q, 0], cylinders[q, 1], cylinders[q, 2]))
    for b in range(boxes.shape[0]):
        if mask & obstacle_bit(n_cyl + b):
            for k in range(n_sensors):
                dx, dy, ox, oy = _ray(x, y, c, s, radius, ir_cos[k], ir_sin[k])
                out[k] = min(out[k], ray_box(ox, oy, dx, dy, boxes[b]))


@njit(cache=True, error_model="numpy", inline="always")
def ir_clamp(cast_range: float, min_range: float, max_range: float, out: np.ndarray) -> None:
    """Turn best hits (m from the rim) into readings: clamped to [min_range, max_range], max_range past cast_range."""
    for k in range(out.shape[0]):
        out[k] = min(max(out[k], min_range), max_range) if out[k] <= cast_range else max_range


@njit(cache=True, error_model="numpy", inline="always")
def _ray(x: float, y: float, c: float, s: float, radius: float, sensor_cos: float,
         sensor_sin: float) -> tuple[float, float, float, float]:
    """World-frame direction and rim origin of an IR ray of a robot at (x, y) heading (c, s)."""
    dx = c * sensor_cos - s * sensor_sin
    dy = s * sensor_cos + c * sensor_sin
    return dx, dy, x + radius * dx, y + radius * dy


class IrCaster:
    """IR readings of every robot from poses alone (the batch backend's casts, and the tracker's emulation)."""

    def __init__(self, world: World, robot: RobotModel) -> None:
        self.world = world
        self.robot = robot
        self._boxes = segments_to_boxes(world.segments)
        self._grid = build_proximity_grid(world.arena_side, world.cylinders, self._boxes,
                                          robot.radius + robot.ir_max_range)
        angles = robot.ir_angle_array()
        self._cos = np.cos(angles)
        self._sin = np.sin(angles)

    def readings(self, px: np.ndarray, py: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """Return the IR readings (n, sensors), m from each rim, of robots at (px, py) m heading rad (world frame)."""
        n = px.shape[0]
        d2 = np.empty((n, n))
        pairwise_d2(px, py, d2)
        cos_h = np.cos(heading)
        sin_h = np.sin(heading)
        out = np.empty((n, len(self._cos)))
        robot = self.robot
        for i in range(n):
            cast_ir(i, px, py, cos_h, sin_h, d2, robot.radius, self._cos, self._sin, robot.ir_max_range,
                    robot.ir_min_range, robot.ir_max_range, self.world.arena_side, self.world.cylinders,
                    self._boxes, self._grid, out[i])
        return out


def emulate_range_bearing(poses: np.ndarray, sensor_range: float, goal: tuple[float, float],
                          range_noise: float = 0.0, bearing_noise: float = 0.0, seed: int = 0,
                          step: int = 0) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float]]:
    """Emulate the overhead tracker for every robot from ground-truth poses (n, 3).

    Returns per robot: (neighbour indices, ranges m, bearing_x, bearing_y) nearest first, and the
    goal bearing unit vector (gx, gy), all in that robot's frame.
    """
    poses = np.asarray(poses, dtype=np.float64)
    n = poses.shape[0]
    px = np.ascontiguousarray(poses[:, 0])
    py = np.ascontiguousarray(poses[:, 1])
    cos_h = np.cos(poses[:, 2])
    sin_h = np.sin(poses[:, 2])
    d2 = np.empty((n, n))
    pairwise_d2(px, py, d2)
    out = []
    size = max(n, 1)
    for i in range(n):
        order = np.zeros(size, dtype=np.int64)
        ranges = np.zeros(size)
        bear_x = np.zeros(size)
        bear_y = np.zeros(size)
        count = sense_neighbours(i, px, py, cos_h, sin_h, d2, sensor_range, n, range_noise, bearing_noise,
                                 seed, step, order, ranges, bear_x, bear_y)
        gx, gy = goal_vector(px[i], py[i], cos_h[i], sin_h[i], goal[0], goal[1])
        out.append((order[:count], ranges[:count], bear_x[:count], bear_y[:count], gx, gy))
    return out
