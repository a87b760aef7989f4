"""FLOCK_CALLBACK_BUDGET: the executors time every callback and name the ones over the budget.

A node with a quick timer and a deliberately slow one (it sleeps past the budget: the slow callback under test,
not a wait) spins on the executor ``make_executor`` returns, until both ran (bounded by a generous deadline).
Off (unset), the executor is rclpy's own: nothing is timed.
"""
from __future__ import annotations

import time
from typing import Any, Callable, ContextManager, Iterator

import pytest

SLOW_S = 0.3  # s: the slow callback's run, over the 0.1 s budget of these tests
DEADLINE_S = 60.0  # s: generous bound on spinning until both callbacks ran


class Lines:
    """A logger that keeps its warnings."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, line: str) -> None:
        self.lines.append(line)


@pytest.fixture()
def node(ros_env_factory: Callable[[int], ContextManager[None]]) -> Iterator[Any]:
    import rclpy
    from rclpy.node import Node

    with ros_env_factory(88):
        rclpy.init()  # the default context: make_executor's executors use it
        host = Node("budget_test")
        yield host
        host.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture()
def record(monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    from flocking_ros import budget

    monkeypatch.setenv(budget.BUDGET_ENV, "0.1")
    times = budget.process_times(0.1)
    times.logger, times.longest, times.longest_name = Lines(), 0.0, ""
    yield times
    times.longest, times.longest_name = 0.0, ""


def _spin_both(node: Any, executor: Any) -> None:
    ran: list[str] = []
    quick = node.create_timer(0.01, lambda: ran.append("quick"))

    def slow() -> None:
        time.sleep(SLOW_S)  # the slow callback itself
        ran.append("slow")

    slow_timer = node.create_timer(0.02, slow)
    from flocking_ros.spin import add_nodes

    add_nodes(executor, [node])
    deadline = time.monotonic() + DEADLINE_S
    while not ("slow" in ran and "quick" in ran) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    node.destroy_timer(quick)
    node.destroy_timer(slow_timer)
    assert "slow" in ran and "quick" in ran


def test_a_callback_over_the_budget_is_named(node: Any, record: Any) -> None:
    from flocking_ros.budget import TimedExecutor
    from flocking_ros.spin import make_executor, report_callbacks

    executor = make_executor("single")
    assert isinstance(executor, TimedExecutor)
    _spin_both(node, executor)
    over = [line for line in record.logger.lines if "over the 0.1 s budget" in line]
    assert len(over) == 1 and "/budget_test: Timer 0.02 s -> _spin_both.<locals>.slow" in over[0], record.logger.lines
    assert record.longest >= SLOW_S
    report_callbacks()
    assert record.logger.lines[-1].startswith("longest callback ") and "slow" in record.logger.lines[-1]


def test_the_events_executor_is_timed_through_the_callbacks(node: Any, record: Any) -> None:
    from flocking_ros.spin import make_executor

    _spin_both(node, make_executor("events"))
    assert any("_spin_both.<locals>.slow" in line for line in record.logger.lines), record.logger.lines


def test_off_the_executor_is_rclpys_own(node: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    from rclpy.executors import SingleThreadedExecutor

    from flocking_ros.budget import BUDGET_ENV, budget_from_env
    from flocking_ros.spin import make_executor

    for off in ("", "0"):
        monkeypatch.setenv(BUDGET_ENV, off)
        assert budget_from_env() == 0.0
        assert type(make_executor("single")) is SingleThreadedExecutor
    monkeypatch.setenv(BUDGET_ENV, "soon")
    with pytest.raises(ValueError, match=BUDGET_ENV):
        budget_from_env()
