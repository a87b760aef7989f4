"""A RunTrial goal as a TrialSpec, and SetFailureRate's change of the running trial's theta (no ROS graph)."""
from __future__ import annotations

import math

import pytest

from flocking_core.ld.params import LDParams, ParameterError
from flocking_core.trial.spec import SpecError, TrialSpec
from flocking_core.world.layout import WorldError, load_world
from flocking_interfaces.action import RunTrial
from flocking_ros.adapter import fill_params_msg
from trial_manager.goal import NoTrialRunning, spec_from_goal, with_failure_rate


def _goal(**fields) -> RunTrial.Goal:
    params = fields.pop("params", None)
    goal = RunTrial.Goal(**fields)
    if params is not None:
        goal.use_parameters = True
        fill_params_msg(goal.parameters, dict(LDParams.default().as_dict(), **params))
    return goal


def test_empty_goal_is_the_default_trial_in_the_default_world():
    spec, world, name = spec_from_goal(_goal(seed=3), "obs2", 0)
    assert (name, world.name, world.robots) == ("obs2", "obs2", load_world("obs2").robots)
    assert spec == TrialSpec(params=LDParams.default(), theta=0.0, seed=3, timeout=600.0)


def test_goal_fields_and_robot_count_reach_the_spec_and_world():
    spec, world, name = spec_from_goal(_goal(world="obs1", theta=0.25, seed=9, timeout=12.5, params={"V": 0.1, "N": 3}),
                                       "obs2", 7)
    assert (name, world.name, world.robots) == ("obs1", "obs1", 7)
    assert (spec.theta, spec.seed, spec.timeout) == (0.25, 9, 12.5)
    assert spec.params == LDParams.default().replace(V=0.1, N=3)


@pytest.mark.parametrize("fields, error, word", [
    (dict(world="no_such_world"), WorldError, "world"),
    (dict(theta=1.5), SpecError, "theta"),
    (dict(theta=-0.1), SpecError, "theta"),
    (dict(theta=math.nan), SpecError, "theta"),
    (dict(timeout=-1.0), SpecError, "timeout"),
    (dict(timeout=math.inf), SpecError, "timeout"),
    (dict(timeout=1e6), SpecError, "timeout"),
    (dict(seed=-1), SpecError, "seed"),
    (dict(params={"V": 5.0}), ParameterError, "V"),
    (dict(params={"C": math.nan}), ParameterError, "C"),
])
def test_bad_goal_is_refused_with_the_field_named(fields, error, word):
    with pytest.raises(error, match=word):
        spec_from_goal(_goal(**fields), "obs1", 0)


def test_failure_rate_changes_only_theta_of_the_running_trial():
    running = TrialSpec(params=LDParams.default().replace(V=0.1), theta=0.0, seed=5, timeout=30.0)
    changed = with_failure_rate(running, 0.4)
    assert changed == TrialSpec(params=running.params, theta=0.4, seed=5, timeout=30.0)


def test_failure_rate_without_a_trial_is_refused():
    with pytest.raises(NoTrialRunning, match="no trial is running"):
        with_failure_rate(None, 0.1)


@pytest.mark.parametrize("theta", [1.5, -0.1, math.nan])
@pytest.mark.parametrize("running", [None, TrialSpec()])
def test_failure_rate_out_of_range_is_refused_first(theta, running):
    with pytest.raises(SpecError, match="theta must be"):
        with_failure_rate(running, theta)
