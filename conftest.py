"""Shared fixtures: a test-unique, host-local ROS 2 environment for tests that start real nodes; the test classes.

A session fixture removes stale Fast DDS shared-memory files (``flocking_ros.shm``: those no living
process holds) before the first test and after the last, so killed test processes leave none behind.

Every test gets its classes (markers registered in pyproject.toml) here, at collection: ``ros`` when it
asks for ``ros_env_factory`` (directly or through a fixture) or is listed in ``ROS``; ``root``, ``docker``
and ``slow`` from the tables below. A key is a test file or ``file::test`` (parameters left out).
``bash scripts/test.sh --quick`` runs what is none of them; tests/test_markers.py keeps the tables true.
"""
from __future__ import annotations

import contextlib
import os
from typing import Callable, ContextManager, Iterable, Iterator

import pytest

_KEYS = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY")

ROS_FIXTURE = "ros_env_factory"
# Tests that start rclpy nodes or ROS processes without ROS_FIXTURE (they set a domain of their own).
ROS = frozenset({
    "tests/test_interfaces.py::test_range_bearing_pubsub_across_processes",
    "ws/src/trial_manager/test/test_bag.py::test_recorder_abort_writes_the_reason",
    "tests/test_supervision.py::test_security_enable_is_refused",  # flock up: the node processes refuse at start
    "tests/test_containers.py",  # the swarm's nodes in containers, flock run-trial from the host
})
# Network namespaces, iptables or ROS 1 in a namespace: root only (these skip themselves without it).
ROOT = frozenset({
    "tests/test_lan.py",
    "tests/test_fleet_lan.py",
    "tests/test_scout_loop.py",
    "tests/test_scout.py::test_scouts_driven_by_flock_robot_over_ros1",
})
# Docker and the swarm's image (skipped without them).
DOCKER = frozenset({
    "tests/test_containers.py",
})
# More than about 20 s on this 2-core machine (shared, load 5-6), or a whole optimisation or cluster per test. The
# ROS-free ones measured (--durations and CPU s, self + children, warm numba cache); the ROS ones by what they
# run: a graph (Graph, flock up, flock lab, a LAN or containers) brought up for trials.
SLOW = frozenset({
    "ws/src/flock_cli/test/test_optimize_cli.py::test_kill_and_resume_with_the_batch_engine",
    "ws/src/flock_cli/test/test_optimize_store_errors.py",  # a flock optimize process (smoke) in every test
    "ws/src/flocking_core/test/test_optimize_runner.py::test_ray_backend_on_a_local_instance_gives_the_same_results",
    "ws/src/flocking_core/test/test_optimize_ray_cluster.py",  # two ray start processes, a host killed mid-run
    "tests/test_lab_camera.py::test_flock_tracker_params_checks_a_settings_file",
    "tests/test_lab_camera.py::test_flock_lab_plays_a_video_file_and_flock_tracker_answers",
    "tests/test_bag_crash.py",
    "tests/test_containers.py",
    "tests/test_discovery.py",
    "tests/test_fleet.py",
    "tests/test_fleet_lan.py",
    "tests/test_lab_drive.py",
    "tests/test_lab_loop.py",
    "tests/test_lab_worlds.py",
    "tests/test_lan.py::test_lossy_realtime_trial_and_link_cut",
    "tests/test_real_protocol.py::test_protocol_results_resume_analysis_and_figure",
    "tests/test_reference_costs.py::test_graph_trials_unchanged",
    "tests/test_ros_graph.py",
    "tests/test_scout.py::test_scouts_driven_by_flock_robot_over_ros1",
    "tests/test_scout_loop.py",
    "tests/test_stray_input.py",
    "tests/test_supervision.py::test_flock_up_supervises_and_stops_every_child_on_sigterm",
    "tests/test_supervision.py::test_run_trial_fails_clearly_when_the_trial_manager_dies",
    "tests/test_trial_records.py",
    "ws/src/flock_cli/test/test_graph_worlds.py::test_run_trial_with_my_world_file_through_the_graph",
    "ws/src/trial_manager/test/test_goal_answers.py",
})
CLASSES = {"ros": ROS, "docker": DOCKER, "root": ROOT, "slow": SLOW}  # marker name -> its table


def classes_of(nodeid: str, fixtures: Iterable[str]) -> set[str]:
    """Return the markers of the test ``nodeid`` (relative to the repository) that asks for ``fixtures``."""
    test = nodeid.split("[", 1)[0]
    keys = {test, test.split("::", 1)[0]}
    classes = {name for name, table in CLASSES.items() if keys & table}
    if ROS_FIXTURE in fixtures:
        classes.add("ros")
    return classes


@pytest.hookimpl(tryfirst=True)  # before -m deselects by marker
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark every collected test with its classes (see the module docstring)."""
    for item in items:
        for name in sorted(classes_of(item.nodeid, getattr(item, "fixturenames", ()))):
            item.add_marker(getattr(pytest.mark, name))


@pytest.fixture(autouse=True)
def _rclpy_only_in_class_ros(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    """Make ``rclpy.init`` fail in a test that is not in the class ``ros``: its place in the tables is wrong."""
    if request.node.get_closest_marker("ros") is not None:
        return
    try:
        from rclpy.context import Context
    except ImportError:  # the workspace is not built: nothing here starts rclpy either
        return

    def refuse(*_: object, **__: object) -> None:
        raise RuntimeError(f"{request.node.nodeid} starts rclpy but is not in the class ros: add it to conftest.ROS")

    monkeypatch.setattr(Context, "init", refuse)


@contextlib.contextmanager
def isolated_ros_env(offset: int) -> Iterator[None]:
    """Set an isolated ROS environment for the duration; restore the previous values afterwards.

    ROS_DOMAIN_ID is derived from this process's id and ``offset`` (1..100); discovery is LOCALHOST.
    """
    saved = {k: os.environ.get(k) for k in _KEYS}
    os.environ["ROS_DOMAIN_ID"] = str(1 + (os.getpid() + offset) % 100)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@pytest.fixture(scope="session")
def ros_env_factory() -> Callable[[int], ContextManager[None]]:
    """Give tests an isolated ROS environment, used as a context manager (see isolated_ros_env)."""
    return isolated_ros_env


@pytest.fixture(scope="session", autouse=True)
def _clean_fast_dds_shm() -> Iterator[None]:
    """Remove stale Fast DDS files from /dev/shm at the start and the end of the session (never a live one)."""
    try:
        from flocking_ros.shm import clean_stale_shm, clean_until_settled
    except ImportError:  # the workspace is not built: nothing here starts Fast DDS either
        yield
        return
    clean_stale_shm()
    yield
    clean_until_settled()  # waits out the files of processes killed in the last seconds
