"""The embodied pybullet backend: motion, contacts, failures, IR and determinism."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pybullet")

from flocking_core.physics import make_backend  # noqa: E402
from flocking_core.physics.pybullet_backend import PybulletBackend  # noqa: E402
from flocking_core.world.geometry import segments_to_boxes  # noqa: E402
from flocking_core.world.layout import World, load_robot  # noqa: E402

DT = 0.1
ROBOT = load_robot()
R = ROBOT.radius


def make_world(robots: int, cylinders=(), segments=(), side: float = 4.0) -> World:
    return World(name="test", arena_side=side, robots=robots, start_area=(0.0, 0.0, 1.0, 1.0),
                 goal_area=(side - 1.0, side - 1.0, side, side),
                 cylinders=np.array(cylinders, dtype=np.float64).reshape(-1, 3),
                 segments=np.array(segments, dtype=np.float64).reshape(-1, 5))


def backend(world: World, poses, **options) -> PybulletBackend:
    physics = PybulletBackend(world, ROBOT, DT, **options)
    physics.reset(np.asarray(poses, dtype=np.float64))
    return physics


def box_distance(x: float, y: float, box: np.ndarray) -> float:
    rx, ry = x - box[0], y - box[1]
    along = max(abs(rx * box[2] + ry * box[3]) - box[4], 0.0)
    across = max(abs(-rx * box[3] + ry * box[2]) - box[5], 0.0)
    return math.hypot(along, across)


def worst_overlap(world: World, poses: np.ndarray) -> float:
    """Largest penetration (m) of any robot into a wall, cylinder, barrier box or other robot."""
    worst = 0.0
    side = world.arena_side
    boxes = segments_to_boxes(world.segments)
    for i, (x, y, _) in enumerate(poses):
        worst = max(worst, R - x, R - y, x + R - side, y + R - side)
        for cx, cy, cr in world.cylinders:
            worst = max(worst, R + cr - math.hypot(x - cx, y - cy))
        for box in boxes:
            worst = max(worst, R - box_distance(x, y, box))
        for j in range(i + 1, len(poses)):
            worst = max(worst, 2 * R - math.hypot(x - poses[j, 0], y - poses[j, 1]))
    return worst


def test_make_backend_builds_it_and_clients_coexist():
    world = make_world(1)
    a = make_backend("pybullet", world, ROBOT, DT)
    b = make_backend("pybullet", world, ROBOT, DT)
    a.reset(np.array([[1.0, 1.0, 0.0]]))
    b.reset(np.array([[2.0, 2.0, math.pi / 2]]))
    a.step(np.array([[0.2, 0.2]]))
    assert a.name == "pybullet"
    assert np.allclose(b.poses(), [[2.0, 2.0, math.pi / 2]])
    assert a.poses()[0, 0] == pytest.approx(1.02, abs=1e-4)


@pytest.mark.parametrize("heading", [0.0, 0.7, -2.0])
def test_straight_drive_moves_v_dt_per_cycle(heading):
    physics = backend(make_world(1), [[2.0, 2.0, heading]])
    for _ in range(10):
        before = physics.poses()[0]
        physics.step(np.array([[0.25, 0.25]]))
        after = physics.poses()[0]
        assert math.hypot(after[0] - before[0], after[1] - before[1]) == pytest.approx(0.025, abs=1e-4)
        assert math.atan2(after[1] - before[1], after[0] - before[0]) == pytest.approx(heading, abs=1e-3)
        assert after[2] == pytest.approx(heading, abs=1e-6)


def test_turning_follows_the_differential_drive_equations():
    physics = backend(make_world(1), [[2.0, 2.0, 0.0]])
    left, right = 0.1, 0.2
    w = (right - left) / ROBOT.wheel_base
    v = 0.5 * (left + right)
    for _ in range(10):
        physics.step(np.array([[left, right]]))
    x, y, heading = physics.poses()[0]
    t = 10 * DT
    assert heading == pytest.approx(w * t, abs=1e-4)
    # exact arc of radius v / w
    assert x == pytest.approx(2.0 + v / w * math.sin(w * t), abs=2e-3)
    assert y == pytest.approx(2.0 + v / w * (1 - math.cos(w * t)), abs=2e-3)


def test_robots_never_pass_through_walls_cylinders_barriers_or_each_other():
    rng = np.random.default_rng(7)
    world = make_world(6, cylinders=[(2.0, 2.0, 0.24)], segments=[(1.0, 3.0, 3.0, 3.0, 0.03)])
    poses = np.array([[0.6, 0.6, 0.0], [1.2, 2.0, 0.0], [2.0, 1.0, math.pi / 2], [2.8, 2.0, math.pi],
                      [2.0, 3.5, -math.pi / 2], [3.5, 3.5, 0.8]])
    physics = backend(world, poses)
    worst = 0.0
    for cycle in range(400):
        if cycle % 25 == 0:
            # Mostly drive at the obstacles (towards the centre cylinder) with random perturbations.
            wheels = np.clip(0.3 + rng.normal(0.0, 0.1, size=(6, 2)), -0.3, 0.3)
        current = physics.poses()
        if cycle % 50 < 25:
            # steer every robot towards the cylinder / barrier region
            for i in range(6):
                desired = math.atan2(2.5 - current[i, 1], 2.0 - current[i, 0])
                err = math.atan2(math.sin(desired - current[i, 2]), math.cos(desired - current[i, 2]))
                wheels[i] = (0.3 - 0.1 * err, 0.3 + 0.1 * err)
        physics.step(wheels)
        worst = max(worst, worst_overlap(world, physics.poses()))
    assert worst < 0.01


def test_head_on_into_wall_and_robot_stops_at_contact():
    world = make_world(2)
    physics = backend(world, [[3.5, 2.0, 0.0], [1.0, 1.0, math.pi]])
    for _ in range(300):
        physics.step(np.array([[0.3, 0.3], [0.3, 0.3]]))
    poses = physics.poses()
    assert poses[0, 0] == pytest.approx(world.arena_side - R, abs=0.01)
    assert poses[1, 0] == pytest.approx(R, abs=0.01)
    assert worst_overlap(world, poses) < 0.01


def test_a_robot_pushes_a_working_robot_but_not_a_failed_one():
    world = make_world(2)
    start = [[1.0, 2.0, 0.0], [1.0 + 2 * R + 0.01, 2.0, 0.0]]
    physics = backend(world, start)
    for _ in range(50):
        physics.step(np.array([[0.3, 0.3], [0.0, 0.0]]))
    pushed = physics.poses()
    assert pushed[1, 0] > start[1][0] + 0.3  # a working robot is shoved along

    physics.reset(np.array(start))
    physics.set_failed(1)
    for _ in range(200):
        physics.step(np.array([[0.3, 0.3], [0.3, 0.3]]))  # the failed robot's own command is ignored too
    poses = physics.poses()
    assert np.allclose(poses[1], start[1], atol=1e-9)
    assert 2 * R - (poses[1, 0] - poses[0, 0]) < 0.01
    physics.set_failed(1, False)
    physics.step(np.array([[0.0, 0.0], [0.3, 0.3]]))
    assert physics.poses()[1, 0] > start[1][0] + 0.02


def test_ir_sees_a_wall_ahead_at_the_right_distance_and_max_range_in_free_space():
    world = make_world(2, side=4.0)
    gap = 0.4
    physics = backend(world, [[4.0 - R - gap, 2.0, 0.0], [1.5, 2.0, math.pi / 2]])
    ir = physics.ir_readings()
    angles = ROBOT.ir_angle_array()
    # Sensor k on the rim at angle a sees the wall x = L at distance (gap + R (1 - cos a)) / cos a.
    expected = np.minimum((gap + R * (1 - np.cos(angles))) / np.cos(angles), ROBOT.ir_max_range)
    assert ir[0] == pytest.approx(expected, abs=1e-3)
    assert np.all(ir[1] == ROBOT.ir_max_range)  # nothing within 0.8 m of the second robot's rays


def test_ir_sees_other_robots_and_clamps_to_min_range():
    world = make_world(2)
    physics = backend(world, [[2.0, 2.0, 0.0], [2.0 + 2 * R + 0.05, 2.0, math.pi]])
    ir = physics.ir_readings()
    assert ir[0, 1] == ROBOT.ir_min_range and ir[0, 2] == ROBOT.ir_min_range  # 5 cm < min_range
    assert np.all(ir[:, [1, 2]] == ROBOT.ir_min_range)


def test_ir_cast_range_only_shortens_what_is_reported():
    world = make_world(1)
    full = backend(world, [[4.0 - R - 0.5, 2.0, 0.0]])
    short = backend(world, [[4.0 - R - 0.5, 2.0, 0.0]], ir_cast_range=ROBOT.ir_trigger)
    assert full.ir_readings()[0, 1] == pytest.approx(0.5 + R * (1 - math.cos(math.radians(20))), rel=0, abs=0.05)
    assert np.all(short.ir_readings() == ROBOT.ir_max_range)


def test_short_stepped_trial_on_obs1_is_deterministic():
    from flocking_core.ld.params import LDParams
    from flocking_core.trial.spec import TrialSpec
    from flocking_core.trial.stepper import run_stepped_trial
    from flocking_core.trial.task import F_DEFAULT_THETA

    spec = TrialSpec(params=LDParams.default(), theta=20 * F_DEFAULT_THETA, seed=11, timeout=15.0)
    first = run_stepped_trial(spec, "obs1", backend="pybullet")
    second = run_stepped_trial(spec, "obs1", backend="pybullet")
    assert first.T == pytest.approx(15.0)
    assert (first.C, first.D, first.I, first.failures) == (second.C, second.D, second.I, second.failures)
    assert np.array_equal(first.path_length, second.path_length)
    assert np.all(first.path_length > 0.0)
