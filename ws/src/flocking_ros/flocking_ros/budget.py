"""Find the executor callbacks that block a node: ``FLOCK_CALLBACK_BUDGET=<seconds>``.

With the variable set (e.g. ``FLOCK_CALLBACK_BUDGET=0.2``), ``flocking_ros.spin.make_executor`` returns a
``TimedExecutor``: rclpy's single-threaded executor that times every callback it runs (each step of a
coroutine callback counts on its own: an ``await`` gives the executor back) and logs one warning naming the
callback each time one takes longer than the budget and longer than any before it. At exit
(``flocking_ros.spin.report_callbacks``) it logs the longest callback of the process, over the budget or
not. Unset, empty or ``0``: off,
and the executors are rclpy's own (nothing is timed). The events executor (C++) is timed by wrapping the
callbacks of the nodes' subscriptions, timers and services (``time_callbacks``).
"""
from __future__ import annotations

import os
import time
from typing import Any, Callable, Iterable

import rclpy.logging
from rclpy.executors import SingleThreadedExecutor

BUDGET_ENV = "FLOCK_CALLBACK_BUDGET"


def budget_from_env() -> float:
    """Return the callback budget (s) in ``FLOCK_CALLBACK_BUDGET``, 0.0 when it is off; ValueError when it is bad."""
    text = os.environ.get(BUDGET_ENV, "").strip()
    if not text:
        return 0.0
    try:
        budget = float(text)
    except ValueError:
        raise ValueError(f"{BUDGET_ENV} must be a number of seconds, got '{text}'") from None
    if not budget >= 0.0:
        raise ValueError(f"{BUDGET_ENV} must be >= 0 s, got '{text}'")
    return budget


def _callable_name(function: Any) -> str:
    function = getattr(function, "__wrapped__", function)
    return str(getattr(function, "__qualname__", None) or type(function).__name__)


def entity_name(entity: Any) -> str:
    """Name what an executor runs a callback for: a subscription's topic, a timer, a service, an action."""
    if entity is None:
        return "task"
    kind = type(entity).__name__
    topic = getattr(entity, "topic_name", None) or getattr(entity, "srv_name", None)
    callback = getattr(entity, "callback", None)
    label = f"{kind} {topic}" if topic else kind
    if kind == "Timer":
        label = f"Timer {getattr(entity, 'timer_period_ns', 0) / 1e9:g} s"
    return f"{label} -> {_callable_name(callback)}" if callable(callback) else label


def coroutine_chain(handler: Any) -> str:
    """Where a task's coroutine is suspended (and so resumes): its project frames, outermost first."""
    coro = getattr(handler, "_handler", None)  # rclpy.task.Task keeps its coroutine there
    names: list[str] = []
    while coro is not None and hasattr(coro, "cr_code"):
        code, frame = coro.cr_code, coro.cr_frame
        if "/rclpy/" not in code.co_filename:
            line = f":{frame.f_lineno}" if frame is not None else ""
            names.append(f"{getattr(code, 'co_qualname', code.co_name)}{line}")
        coro = coro.cr_await
    return " > ".join(names)


class CallbackTimes:
    """The longest callback so far, and one warning per new longest one over ``budget`` s."""

    def __init__(self, budget: float, logger: Any = None) -> None:
        self.budget = budget
        self.logger = logger or rclpy.logging.get_logger("callback_budget")
        self.longest = 0.0  # s
        self.longest_name = ""

    def add(self, seconds: float, name: Callable[[], str]) -> None:
        """Note one callback that took ``seconds``; ``name()`` names it (called only when it is a new longest)."""
        if seconds <= self.longest:
            return
        self.longest, self.longest_name = seconds, name()
        if seconds > self.budget:
            self.logger.warning(f"callback over the {self.budget:g} s budget: {seconds:.3f} s in {self.longest_name}")

    def report(self) -> None:
        """Log the longest callback of the process (a warning: it is what the budget was asked for)."""
        over = "over" if self.longest > self.budget else "within"
        self.logger.warning(f"longest callback {self.longest:.3f} s ({over} the {self.budget:g} s budget)"
                            + (f": {self.longest_name}" if self.longest_name else ""))


_PROCESS: list[CallbackTimes] = []  # the process's one record, made on first use


def process_times(budget: float) -> CallbackTimes:
    """Return the callback record of this process (every executor of it shares one)."""
    if not _PROCESS:
        _PROCESS.append(CallbackTimes(budget))
    return _PROCESS[0]


class TimedHandler:
    """An executor's ready task, timed when called; the rest is the task's."""

    def __init__(self, task: Any, entity: Any, node: Any, times: CallbackTimes, nodes: Callable[[], Any]) -> None:
        self.task, self.entity, self.node, self.times, self.nodes = task, entity, node, times, nodes
        self.where = coroutine_chain(task)  # before the step: where a coroutine resumes

    def label(self) -> str:
        """Name the callback: its node (a task's: the executor's nodes), its entity, where its coroutine resumed."""
        nodes = [self.node] if self.node is not None else list(self.nodes())
        owner = ", ".join(node.get_fully_qualified_name() for node in nodes)
        return f"{owner + ': ' if owner else ''}{entity_name(self.entity)}{' @ ' + self.where if self.where else ''}"

    def __call__(self) -> None:
        """Run the task's step, timed."""
        start = time.perf_counter()
        try:
            self.task()
        finally:
            self.times.add(time.perf_counter() - start, self.label)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.task, name)


class TimedExecutor(SingleThreadedExecutor):
    """rclpy's single-threaded executor, timing every callback it runs (see the module docstring)."""

    def __init__(self, budget: float, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.times = process_times(budget)

    def wait_for_ready_callbacks(self, *args: Any, **kwargs: Any) -> Any:
        """Return rclpy's next ready callback, timed when the executor runs it."""
        ready: tuple[Any, Any, Any] = super().wait_for_ready_callbacks(*args, **kwargs)
        task, entity, node = ready
        return TimedHandler(task, entity, node, self.times, self.get_nodes), entity, node


def time_callbacks(nodes: Iterable[Any], times: CallbackTimes) -> None:
    """Wrap the callbacks of every subscription, timer and service of ``nodes`` to time them (events executor)."""
    for node in nodes:
        owner = node.get_fully_qualified_name()
        entities: list[Any] = [*node.subscriptions, *node.timers, *node.services]
        for entity in entities:
            entity.callback = _timed(entity.callback, f"{owner}: {entity_name(entity)}", times)


def _timed(callback: Callable[..., Any], label: str, times: CallbackTimes) -> Callable[..., Any]:
    def timed(*args: Any) -> Any:
        start = time.perf_counter()
        try:
            return callback(*args)
        finally:
            times.add(time.perf_counter() - start, lambda: label)

    timed.__wrapped__ = callback  # type: ignore[attr-defined]
    return timed
