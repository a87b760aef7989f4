"""Sensor emulation and geometry: range/bearing, goal bearing, IR rays, contacts, start poses."""
import math

import numpy as np
import pytest

from flocking_core.physics.batch import BatchBackend
from flocking_core.world.geometry import (
    build_proximity_grid,
    ray_box,
    ray_circle,
    resolve_contacts,
    segments_to_boxes,
    start_poses,
)
from flocking_core.world.layout import load_robot, load_world, world_from_dict
from flocking_core.world.sensing import emulate_range_bearing

ROBOT = load_robot()


def open_world(robots=3):
    return world_from_dict({"name": "open", "arena_side": 6.0, "robots": robots,
                            "start_area": {"corner": [0, 0], "size": 2.0}, "goal_area": {"corner": [5, 5], "size": 1.0},
                            "cylinders": [{"x": 4.0, "y": 1.0, "radius": 0.24}],
                            "segments": [{"start": [3.0, 4.0], "end": [4.0, 4.0], "thickness": 0.06}]})


def test_range_and_bearing_in_the_robot_frame_nearest_first():
    poses = np.array([[1.0, 1.0, math.pi / 2], [1.0, 2.0, 0.0], [3.0, 1.0, 0.0]])
    readings = emulate_range_bearing(poses, 3.0, (5.5, 5.5))
    order, ranges, bx, by, gx, gy = readings[0]
    assert list(order) == [1, 2] and ranges == pytest.approx([1.0, 2.0])
    # Robot 0 faces +y: robot 1 (north) is straight ahead, robot 2 (east) is to its right.
    assert (bx[0], by[0]) == pytest.approx((1.0, 0.0)) and (bx[1], by[1]) == pytest.approx((0.0, -1.0))
    assert math.atan2(gy, gx) == pytest.approx(-math.pi / 4)
    assert list(emulate_range_bearing(poses, 1.5, (5.5, 5.5))[0][0]) == [1]  # robot 2 is beyond range


def test_bearing_noise_is_seeded_and_off_by_default():
    poses = np.array([[1.0, 1.0, 0.0], [2.0, 1.0, 0.0]])
    exact = emulate_range_bearing(poses, 3.0, (5, 5))[0][1]
    noisy = [emulate_range_bearing(poses, 3.0, (5, 5), 0.05, 0.05, seed=7, step=3)[0][1] for _ in range(2)]
    assert exact == pytest.approx([1.0]) and noisy[0] == pytest.approx(noisy[1]) and noisy[0][0] != 1.0


def test_ray_primitives():
    assert ray_circle(0.0, 0.0, 1.0, 0.0, 2.0, 0.0, 0.5) == pytest.approx(1.5)
    assert ray_circle(0.0, 0.0, -1.0, 0.0, 2.0, 0.0, 0.5) == math.inf
    box = segments_to_boxes(np.array([[2.0, -1.0, 2.0, 1.0, 0.1]]))[0]
    assert ray_box(0.0, 0.0, 1.0, 0.0, box) == pytest.approx(1.9)
    assert ray_box(0.0, 0.0, 0.0, 1.0, box) == math.inf


@pytest.mark.parametrize("heading, sensor, distance", [
    (0.0, None, None),  # nothing near: every sensor reads max range
    (math.pi, 1, 0.5 - 0.12),  # facing the x = 0 wall from x = 0.5
])
def test_ir_sees_walls_at_the_right_distance(heading, sensor, distance):
    world = open_world(robots=1)
    backend = BatchBackend(world, ROBOT, 0.1)
    backend.reset(np.array([[0.5 if sensor else 2.5, 2.5, heading]]))
    ir = backend.ir_readings()[0]
    if sensor is None:
        assert ir == pytest.approx([ROBOT.ir_max_range] * 4)
    else:
        angle = ROBOT.ir_angles[sensor]
        expected = (distance + ROBOT.radius - ROBOT.radius * math.cos(angle)) / math.cos(angle)
        assert ir[sensor] == pytest.approx(expected, abs=1e-9)


def test_ir_sees_cylinders_boxes_and_failed_robots():
    world = open_world(robots=2)
    backend = BatchBackend(world, ROBOT, 0.1)
    backend.reset(np.array([[3.4, 1.0, 0.0], [1.0, 3.0, 0.0]]))  # robot 0 faces the cylinder at (4, 1)
    angle = ROBOT.ir_angles[1]
    ox, oy = 3.4 + ROBOT.radius * math.cos(angle), 1.0 + ROBOT.radius * math.sin(angle)
    dx, dy = math.cos(angle), math.sin(angle)
    b = (ox - 4.0) * dx + (oy - 1.0) * dy
    c = (ox - 4.0) ** 2 + (oy - 1.0) ** 2 - 0.24 ** 2
    expected = -b - math.sqrt(b * b - c)  # independent ray-circle solution
    assert backend.ir_readings()[0][[1, 2]] == pytest.approx([expected] * 2)
    backend.reset(np.array([[3.5, 3.6, math.pi / 2], [1.0, 1.0, 0.0]]))  # robot 0 faces the barrier
    assert min(backend.ir_readings()[0]) < 0.3
    # Robot 0, failed, sits 0.3 m along robot 1's right-front ray.
    direction = math.pi / 2 + ROBOT.ir_angles[2]
    ox, oy = 1.0 + ROBOT.radius * math.cos(direction), 1.0 + ROBOT.radius * math.sin(direction)
    far = 0.3 + ROBOT.radius
    backend.reset(np.array([[ox + far * math.cos(direction), oy + far * math.sin(direction), 0.0],
                            [1.0, 1.0, math.pi / 2]]))
    backend.set_failed(0)
    assert backend.ir_readings()[1][2] == pytest.approx(0.3)  # the failed robot is still seen


def test_contacts_separate_robots_and_obstacles_and_never_move_failed_robots():
    world = load_world("obs2")
    boxes = segments_to_boxes(world.segments)
    grid = build_proximity_grid(world.arena_side, world.cylinders, boxes, ROBOT.radius)
    px = np.array([2.1, 2.15, 0.05, 3.9])
    py = np.array([2.0, 2.0, 3.0, 3.9])  # inside a cylinder, overlapping robot 0, in a wall, on the barrier
    movable = np.array([True, False, True, True])
    resolve_contacts(px, py, movable, ROBOT.radius, world.arena_side, world.cylinders, boxes, grid, 8)
    assert (px[1], py[1]) == (2.15, 2.0)
    assert math.hypot(px[0] - px[1], py[0] - py[1]) >= 2 * ROBOT.radius - 1e-9
    assert math.hypot(px[0] - 2.1, py[0] - 2.1) >= 0.24 + ROBOT.radius - 1e-3
    assert px[2] >= ROBOT.radius


def test_start_poses_are_inside_a_non_overlapping_and_seeded():
    world = load_world("obs1")
    poses = start_poses(world, ROBOT, 11)
    x0, y0, x1, y1 = world.start_area
    assert np.all((poses[:, 0] >= x0 + ROBOT.radius) & (poses[:, 0] <= x1 - ROBOT.radius))
    assert np.all((poses[:, 1] >= y0 + ROBOT.radius) & (poses[:, 1] <= y1 - ROBOT.radius))
    gaps = np.hypot(poses[:, None, 0] - poses[None, :, 0], poses[:, None, 1] - poses[None, :, 1])
    gaps += np.eye(len(poses)) * 9
    assert gaps.min() >= 2 * ROBOT.radius
    assert np.array_equal(poses, start_poses(world, ROBOT, 11))
    assert not np.array_equal(poses, start_poses(world, ROBOT, 12))
    assert np.all(np.abs(poses[:, 2]) <= math.pi)
