"""Reposition planning (flocking_core.lab): deadlock-prone swaps get conflict-free plans, bad inputs are refused.

World frame, metres. A plan is checked here independently of the planner: every robot ends on its
target, keeps its clearance from obstacles, and no two robots come closer than the plan's hard floor
(2 radii + HARD_GAP) unless they started closer.
"""
import math

import numpy as np
import pytest

from flocking_core.lab.config import RepositionConfig, RepositionError
from flocking_core.lab.grid import PlanGrid, clearance
from flocking_core.lab.plan import HARD_GAP, Plan, Planner
from flocking_core.lab.reposition import Repositioner
from flocking_core.trial.engine import BatchEngine
from flocking_core.trial.spec import TrialSpec
from flocking_core.world.geometry import start_poses
from flocking_core.world.layout import load_robot, load_world, world_from_dict

ROBOT = load_robot("moorebot")
CORRIDOR = {  # a 0.5 m wide corridor along x from 1.5 to 5.0 m, open at both ends
    "name": "corridor", "arena_side": 6.7, "robots": 2,
    "start_area": {"corner": [0.0, 0.0], "size": 1.0}, "goal_area": {"corner": [5.7, 5.7], "size": 1.0},
    "segments": [{"start": [1.5, 3.0], "end": [5.0, 3.0], "thickness": 0.04},
                 {"start": [1.5, 3.5], "end": [5.0, 3.5], "thickness": 0.04}],
}


def plan_for(world, starts, targets):
    grid = PlanGrid(world, ROBOT, 0.1, 0.04, 0.2)
    return Planner(grid, ROBOT, RepositionConfig()).plan(starts, targets, np.zeros(len(starts), dtype=bool))


def check_plan(world, plan: Plan, starts, targets):
    """Check that the plan ends on the targets, clear of obstacles, pairwise apart (sampled between ticks)."""
    paths = plan.paths
    assert np.allclose(paths[:, 0], starts) and np.allclose(paths[:, -1], targets)
    fine = np.concatenate([paths[:, :-1] * (1 - f) + paths[:, 1:] * f for f in np.linspace(0, 1, 5)[:-1]], axis=1)
    room = clearance(world, fine.reshape(-1, 2))
    assert room.min() >= ROBOT.radius - 1e-6
    start_gap = np.hypot(*(starts[:, None] - starts[None, :]).transpose(2, 0, 1))
    for i in range(len(paths)):
        for j in range(i + 1, len(paths)):
            gap = np.hypot(*(fine[i] - fine[j]).T).min()
            assert gap >= min(2 * ROBOT.radius + HARD_GAP, start_gap[i, j]) - 1e-6, (i, j, gap)


def test_four_robots_swap_opposite_corners_of_a_small_square():
    world = load_world("obs1")
    corners = np.array([[3.0, 3.0], [3.6, 3.0], [3.6, 3.6], [3.0, 3.6]])
    targets = corners[[2, 3, 0, 1]]
    plan = plan_for(world, corners, targets)
    check_plan(world, plan, corners, targets)
    assert plan.ends.max() * plan.tick_s < 30.0


def test_two_robots_swap_ends_of_a_corridor_too_narrow_to_pass():
    world = world_from_dict(CORRIDOR)
    starts = np.array([[1.8, 3.25], [4.7, 3.25]])
    targets = starts[::-1].copy()
    plan = plan_for(world, starts, targets)
    check_plan(world, plan, starts, targets)
    # One of them has to leave the corridor to let the other through.
    left_corridor = ((plan.paths[..., 0] < 1.5) | (plan.paths[..., 0] > 5.0)).any(axis=1)
    assert left_corridor.any()


def test_plans_ten_robots_from_a_trial_end_to_the_next_start_quickly():
    world = load_world("obs1")
    trajectory = BatchEngine(world).run([TrialSpec(seed=3, record=True)])[0].trajectory
    assert trajectory is not None
    starts = trajectory.poses[-1][:, :2]
    targets = start_poses(world, ROBOT, 4)[:, :2]
    grid = PlanGrid(world, ROBOT, 0.1, 0.04, 0.2)
    planner = Planner(grid, ROBOT, RepositionConfig())
    plan = planner.plan(starts, targets, np.zeros(len(starts), dtype=bool))
    # Quickly in work, not in wall time (a busy machine is slow): the first priority order or nearly so.
    assert planner.orders_tried <= 2, planner.orders_tried
    check_plan(world, plan, starts, targets)


@pytest.mark.parametrize("change, match", [
    (lambda t: t.__setitem__((2, 0), math.nan), "robot 2: target"),
    (lambda t: t.__setitem__((4, slice(0, 2)), (2.1, 2.1)), "robot 4: target .* overlapping an obstacle"),
    (lambda t: t.__setitem__((1, slice(0, 2)), (7.0, 1.0)), "robot 1: target .* outside the arena"),
    (lambda t: t.__setitem__((5, slice(0, 2)), t[6, :2] + 0.1), "robots 5 and 6: targets"),
])
def test_bad_targets_are_refused_naming_the_robot(change, match):
    world = load_world("obs1")
    poses = start_poses(world, ROBOT, 1) + [3.0, 3.0, 0.0]
    targets = start_poses(world, ROBOT, 2)
    change(targets)
    with pytest.raises(RepositionError, match=match):
        Repositioner(world, ROBOT).start(poses, targets, 0.0)


def test_wrong_shapes_and_missing_poses_are_refused():
    world = load_world("obs1")
    targets = start_poses(world, ROBOT, 2)
    poses = targets + [3.0, 3.0, 0.0]
    with pytest.raises(RepositionError, match=r"target must have shape \(10, 3\)"):
        Repositioner(world, ROBOT).start(poses, targets[:, :2], 0.0)
    with pytest.raises(RepositionError, match=r"shape \(n, 3\)"):
        Repositioner(world, ROBOT).start(poses[:, :2], targets, 0.0)
    poses[7] = math.nan
    with pytest.raises(RepositionError, match="robot 7: pose"):
        Repositioner(world, ROBOT).start(poses, targets, 0.0)


def test_an_unreachable_target_is_refused_naming_the_robot():
    corners = [[2.5, 2.5], [3.5, 2.5], [3.5, 3.5], [2.5, 3.5]]
    box = [{"start": corners[k], "end": corners[(k + 1) % 4], "thickness": 0.04} for k in range(4)]
    world = world_from_dict({**CORRIDOR, "segments": box})  # a closed box around (3, 3)
    poses = np.array([[1.0, 1.0, 0.0], [5.0, 5.0, 0.0]])
    targets = np.array([[3.0, 3.0, 0.0], [5.5, 5.0, 0.0]])
    with pytest.raises(RepositionError, match="robot 0: no obstacle-free path"):
        Repositioner(world, ROBOT).start(poses, targets, 0.0)


@pytest.mark.parametrize("field, value", [("timeout_s", -1.0), ("position_tolerance", 0.0),
                                          ("heading_tolerance", math.nan), ("priority_orders", 0),
                                          ("settle_fraction", 1.5)])
def test_config_checks_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"RepositionConfig.{field}"):
        RepositionConfig(**{field: value})
