"""Driving a reposition (flocking_core.lab.reposition) on the batch backend from noisy tracked poses.

World frame, metres, radians; 10 Hz steps of simulated time. Collisions are judged on the ground
truth: centres closer than 2 radii (less 1 mm of contact slack), pairs touching at the start left out.
"""
import math
import re

import numpy as np
import pytest

from flocking_core.lab.config import RepositionConfig
from flocking_core.lab.grid import clearance
from flocking_core.lab.reposition import Repositioner
from flocking_core.physics import make_backend
from flocking_core.trial.engine import BatchEngine
from flocking_core.trial.spec import TrialSpec
from flocking_core.world.geometry import start_poses
from flocking_core.world.layout import load_robot, load_world, with_robot_count

ROBOT = load_robot("moorebot")
DT = 0.1
NOISE = np.array([0.005, 0.005, math.radians(2.0)])
SLACK = 1e-3


def gaps(poses):
    d = np.hypot(*(poses[:, None, :2] - poses[None, :, :2]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    return d


def drive(world, start, targets, seed, config=None, hide=None, max_s=120.0, delay=0):
    """Run a reposition to the end; (repositioner, final true poses, smallest gap change, wheels seen).

    ``delay`` control periods pass before a command reaches the wheels (camera, tracker, network).
    """
    rng = np.random.default_rng(seed)
    physics = make_backend("batch", world, ROBOT, DT)
    physics.reset(start)
    rep = Repositioner(world, ROBOT, config or RepositionConfig())
    rep.start(start + rng.normal(0.0, NOISE, start.shape), targets, 0.0)
    touching = gaps(start) < 2 * ROBOT.radius - SLACK
    worst_gap, peak, t = math.inf, 0.0, 0.0
    on_the_way = [np.zeros((len(start), 2))] * delay
    while not rep.done and t < max_s:
        seen = physics.poses() + rng.normal(0.0, NOISE, start.shape)
        if hide is not None:
            seen[hide(t)] = math.nan
        wheels = rep.step(t, seen)
        assert wheels.shape == (len(start), 2) and np.isfinite(wheels).all()
        peak = max(peak, float(np.abs(wheels).max()))
        on_the_way.append(wheels)
        physics.step(on_the_way.pop(0))
        t += DT
        truth = physics.poses()
        worst_gap = min(worst_gap, float(np.where(touching, np.inf, gaps(truth)).min()) - 2 * ROBOT.radius)
        assert clearance(world, truth[:, :2]).min() >= ROBOT.radius - SLACK
    return rep, physics.poses(), worst_gap, peak


def errors(poses, targets):
    heading = np.abs((poses[:, 2] - targets[:, 2] + math.pi) % (2 * math.pi) - math.pi)
    return np.hypot(*(poses[:, :2] - targets[:, :2]).T), np.degrees(heading)


@pytest.mark.parametrize("theta, seed", [(0.0, 3), (0.005, 34)])
def test_trial_end_to_next_start_reaches_tolerance_without_collision(theta, seed):
    world = load_world("obs1")
    trajectory = BatchEngine(world).run([TrialSpec(theta=theta, seed=seed, record=True)])[0].trajectory
    assert trajectory is not None
    start, targets = trajectory.poses[-1], start_poses(world, ROBOT, seed + 1)
    rep, final, worst_gap, peak = drive(world, start, targets, seed)
    report = rep.report
    assert rep.done and report.success and report.message == "", report.message
    assert report.elapsed_s <= 90.0
    position, heading = errors(final, targets)
    assert position.max() <= 0.05 and heading.max() <= 10.0
    assert worst_gap >= -SLACK, worst_gap
    assert peak <= ROBOT.max_wheel_speed
    assert [r["robot_id"] for r in report.per_robot] == list(range(10)) and all(r["arrived"] for r in report.per_robot)
    assert report.as_dict()["max_position_error_m"] == report.max_position_error_m
    assert np.array_equal(rep.step(report.elapsed_s + 0.1, final), np.zeros((10, 2)))  # done: zeros


def test_commands_that_arrive_late_are_compensated_by_the_latency():
    """Two control periods of delay (a loaded lab loop): with latency_s the poses are predicted on."""
    world = load_world("obs1")
    start = start_poses(world, ROBOT, 0, area="goal")
    targets = start_poses(world, ROBOT, 1)
    rep, final, worst_gap, _ = drive(world, start, targets, seed=5, config=RepositionConfig(latency_s=0.3), delay=2)
    assert rep.report.success, rep.report.message
    position, heading = errors(final, targets)
    assert position.max() <= 0.05 and heading.max() <= 10.0 and worst_gap >= -SLACK


def test_four_robots_swapping_corners_are_driven_there():
    world = with_robot_count("obs1", 4)
    corners = np.array([[3.0, 3.0, 0.0], [3.6, 3.0, 1.0], [3.6, 3.6, 2.0], [3.0, 3.6, -1.0]])
    targets = corners[[2, 3, 0, 1]] + [0.0, 0.0, 0.5]
    rep, final, worst_gap, _ = drive(world, corners, targets, 1)
    assert rep.report.success, rep.report.message
    assert errors(final, targets)[0].max() <= 0.05 and worst_gap >= 0.0


def test_a_robot_already_there_stays_put():
    world = load_world("obs1")
    start = start_poses(world, ROBOT, 5) + [2.6, 2.6, 0.0]
    targets = start_poses(world, ROBOT, 6)
    targets[0] = start[0] + [0.005, 0.0, 0.02]
    start[0] = targets[0] - [0.005, 0.0, 0.02]
    rep, final, _, _ = drive(world, start, targets, 2)
    assert rep.report.success, rep.report.message
    assert np.hypot(*(final[0, :2] - start[0, :2])) < 0.02


def test_a_robot_lost_by_the_tracker_ends_the_reposition_naming_it():
    world = load_world("obs1")
    start = start_poses(world, ROBOT, 7) + [2.6, 2.6, 0.0]
    targets = start_poses(world, ROBOT, 8)
    rep, _, _, _ = drive(world, start, targets, 3, hide=lambda t: [3] if t >= 2.0 else [])
    report = rep.report
    assert rep.done and not report.success
    assert re.fullmatch(r"robot 3 lost by the tracker for 1\.[01] s during repositioning", report.message)
    assert 2.8 <= report.elapsed_s <= 3.2


def test_a_timeout_names_every_robot_not_there():
    world = load_world("obs1")
    start = start_poses(world, ROBOT, 9) + [2.6, 2.6, 0.0]
    targets = start_poses(world, ROBOT, 10)
    rep, final, _, _ = drive(world, start, targets, 4, RepositionConfig(timeout_s=5.0))
    report = rep.report
    assert rep.done and not report.success and report.elapsed_s == pytest.approx(5.0, abs=0.11)
    assert report.message.startswith("timed out after 5.0 s: robot 0 is ")
    for i in range(10):
        assert f"robot {i} is " in report.message
    assert not any(r["arrived"] for r in report.per_robot)
    assert report.max_position_error_m > 3.0


def test_an_apparent_collision_ends_the_reposition():
    world = load_world("obs1")
    start = start_poses(world, ROBOT, 11) + [2.6, 2.6, 0.0]
    rep = Repositioner(world, ROBOT)
    rep.start(start, start_poses(world, ROBOT, 12), 0.0)
    seen = start.copy()
    seen[4, :2] = seen[5, :2] + [0.1, 0.0]
    assert np.array_equal(rep.step(0.1, seen), np.zeros((10, 2)))
    assert rep.done and not rep.report.success
    assert rep.report.message.startswith("apparent collision: robots 4 and 5 are 0.100 m apart")
