"""The batch engine and the task rules: failures, the end, scoring, determinism, no overlaps."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flocking_core.ld.params import LDParams
from flocking_core.trial.engine import BatchEngine
from flocking_core.trial.spec import SpecError, TrialSpec
from flocking_core.trial.stepper import run_stepped_trial
from flocking_core.trial.task import CostWeights, TaskConfig
from flocking_core.world.geometry import segments_to_boxes
from flocking_core.world.layout import load_robot, load_world, world_from_dict

ROBOT = load_robot()


@pytest.fixture(scope="module")
def obs1():
    return BatchEngine("obs1")


def near_goal_world(robots=6):
    """Build a small arena whose goal area B lies right next to A, so trials end quickly."""
    return world_from_dict({"name": "near", "arena_side": 4.0, "robots": robots,
                            "start_area": {"corner": [0, 0], "size": 1.5},
                            "goal_area": {"corner": [1.6, 1.6], "size": 1.5}, "cylinders": [], "segments": []})


def test_failure_cap_and_order(obs1):
    result = obs1.run([TrialSpec(theta=1.0, seed=4, timeout=30)])[0]
    assert result.failures == 5  # at most half of the 10 robots ever fail
    failed = np.flatnonzero(~np.isnan(result.failed_at))
    assert list(failed) == [0, 1, 2, 3, 4]  # theta = 1: robots fail in index order at the first period
    assert np.all(result.failed_at[failed] == pytest.approx(1.0))


def test_failed_robots_are_frozen(obs1):
    result = obs1.run([TrialSpec(theta=0.05, seed=9, timeout=60, record=True)])[0]
    trajectory = result.trajectory
    assert trajectory is not None and result.failures > 0
    for robot in np.flatnonzero(~np.isnan(result.failed_at)):
        step = int(round(result.failed_at[robot] / 0.1))
        assert np.all(trajectory.poses[step:, robot] == trajectory.poses[step, robot])


def test_trial_ends_when_half_the_robots_are_in_b():
    engine = BatchEngine(near_goal_world())
    result = engine.run([TrialSpec(seed=2, timeout=300)])[0]
    entered = np.sort(result.entered_at[~np.isnan(result.entered_at)])
    assert result.completed and len(entered) >= 3
    assert result.T == pytest.approx(entered[2])  # the third of six robots ends it
    assert result.D == pytest.approx(np.mean(result.path_length[~np.isnan(result.entered_at)]))


def test_timeout_scoring_and_cost_arithmetic(obs1):
    weights = CostWeights()
    for result in obs1.run([TrialSpec(seed=s, timeout=5.0) for s in range(3)]):
        assert not result.completed and result.T == pytest.approx(5.0)
        assert result.D == pytest.approx(np.mean(result.path_length))  # nobody reached B: all robots
        assert result.C == pytest.approx(weights.alpha * result.T + weights.beta * result.D + weights.gamma * result.I)


def test_custom_weights_change_only_the_cost():
    heavy = BatchEngine("obs1", task=TaskConfig(weights=CostWeights(alpha=1.0, beta=0.0, gamma=0.0)))
    result = heavy.run([TrialSpec(seed=1, timeout=20)])[0]
    assert result.C == pytest.approx(result.T)


MIXED = [TrialSpec(params=LDParams.default().replace(N=n, P=p), theta=theta, seed=seed, timeout=timeout, controller=c)
         for n, p, theta, seed, timeout in [
             (4, 1.0, 0.0, 1, 120), (0, 2.0, 0.01, 2, 60), (9, 0.5, 0.005, 3, 200), (2, 1.5, 0.0, 4, 30),
             (4, 1.0, 0.02, 5, 90), (6, 3.0, 0.0, 6, 150), (4, 1.0, 0.005, 7, 100), (3, 1.0, 0.0, 8, 80)]
         for c in ("ld", "centring", "boids")]


def outcome(result):
    return (result.T, result.D, result.I, result.C, result.completed, result.failures)


def test_results_do_not_depend_on_batch_size_composition_or_threads():
    engine = BatchEngine("obs2")
    together = [outcome(r) for r in engine.run(MIXED)]
    alone = [outcome(engine.run([spec])[0]) for spec in MIXED[::5]]
    assert alone == together[::5]
    rng = np.random.default_rng(0)
    order = rng.permutation(len(MIXED))
    fillers = [TrialSpec(seed=100 + k, timeout=40) for k in range(7)]
    shuffled = engine.run(fillers + [MIXED[i] for i in order])[len(fillers):]
    assert [outcome(shuffled[list(order).index(i)]) for i in range(len(MIXED))] == together
    single = BatchEngine("obs2", threads=1)
    assert [outcome(r) for r in single.run(MIXED[:6])] == together[:6]


def test_stepped_trial_reproduces_the_engine():
    engine = BatchEngine("obs2")
    for spec in (TrialSpec(seed=3, theta=0.01, timeout=120), TrialSpec(seed=4, timeout=60, controller="centring")):
        assert outcome(run_stepped_trial(spec, "obs2")) == pytest.approx(outcome(engine.run([spec])[0]), rel=1e-12)


def min_clearances(world, poses):
    """Smallest robot-robot gap and smallest robot-obstacle/wall gap (m) over a trajectory."""
    radius = ROBOT.radius
    x, y = poses[..., 0], poses[..., 1]
    dx = x[:, :, None] - x[:, None, :]
    dy = y[:, :, None] - y[:, None, :]
    d = np.hypot(dx, dy) + np.eye(x.shape[1]) * 1e9
    robot_gap = d.min() - 2 * radius
    wall_gap = min(x.min(), y.min(), world.arena_side - x.max(), world.arena_side - y.max()) - radius
    obstacle_gap = np.inf
    for cx, cy, r in world.cylinders:
        obstacle_gap = min(obstacle_gap, (np.hypot(x - cx, y - cy) - r - radius).min())
    for bx, by, ux, uy, half_len, half_thick in segments_to_boxes(world.segments):
        rx, ry = x - bx, y - by
        along = np.clip(rx * ux + ry * uy, -half_len, half_len)
        across = np.clip(-rx * uy + ry * ux, -half_thick, half_thick)
        qx, qy = bx + along * ux - across * uy, by + along * uy + across * ux
        obstacle_gap = min(obstacle_gap, (np.hypot(x - qx, y - qy) - radius).min())
    return robot_gap, min(wall_gap, obstacle_gap)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31), world_name=st.sampled_from(["obs1", "obs2", "real"]),
       theta=st.sampled_from([0.0, 0.02]), n_max=st.integers(0, 9), speed=st.sampled_from([0.1, 0.3]))
def test_no_robot_ever_overlaps_anything(seed, world_name, theta, n_max, speed):
    world = load_world(world_name)
    engine = BatchEngine(world)
    params = LDParams.default().replace(N=n_max, V=speed, C=0.3)
    result = engine.run([TrialSpec(params=params, theta=theta, seed=seed, timeout=90, record=True)])[0]
    assert result.trajectory is not None
    robot_gap, obstacle_gap = min_clearances(world, result.trajectory.poses)
    assert robot_gap > -0.005 and obstacle_gap > -1e-6


def test_the_defaults_flock_in_obs1():
    engine = BatchEngine("obs1")
    seeds = range(60)
    with_neighbours = engine.run([TrialSpec(seed=s) for s in seeds])
    alone = engine.run([TrialSpec(seed=s, params=LDParams.default().replace(N=0)) for s in seeds])
    assert np.mean([r.completed for r in with_neighbours]) >= 0.9
    assert np.mean([r.I for r in with_neighbours]) < np.mean([r.I for r in alone])


@pytest.mark.parametrize("bad, message", [
    (dict(theta=1.5), "theta"), (dict(theta=math.nan), "theta"), (dict(seed=-1), "seed"), (dict(timeout=0), "timeout"),
    (dict(timeout=math.inf), "timeout"), (dict(controller="magic"), "controller"),
    (dict(bearing_noise=-0.1), "bearing_noise"),
])
def test_bad_specs_are_refused(bad, message):
    with pytest.raises(SpecError, match=message):
        TrialSpec(**bad)


def test_robots_that_do_not_fit_are_reported():
    crowded = world_from_dict({"name": "crowded", "arena_side": 3.0, "robots": 40,
                               "start_area": {"corner": [0, 0], "size": 0.8},
                               "goal_area": {"corner": [2, 2], "size": 1.0}})
    with pytest.raises(SpecError, match="do not fit"):
        BatchEngine(crowded).run([TrialSpec()])
