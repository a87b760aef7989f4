"""``trial_manager`` node: runs, scores and records trials through the simulator and the LD nodes.

Serves the ``/run_trial`` action (``RunTrial``), ``/reposition`` (forwarded to the simulator's
``/swarm_sim/reposition`` while no trial runs), ``/inject_failure`` and ``/set_failure_rate``.
The task rules are the core's ``trial_manager.stepper.TrialBook``: for every ``/sim/cycle`` tick it
applies the watchdog's stops, ends the cycle (paths, entries into B, the end condition), applies
injected and random failures of the next cycle, adds the spread, and answers ``/sim/go``.

A goal with an unknown world, a theta outside [0, 1], a bad seed/timeout or bad LD parameters is
rejected; the reason is logged and published on ``/trial_manager/rejected`` (std_msgs/String,
"<number>: <reason>", numbered from 1), since an action rejection carries no text.
Each trial is recorded as a rosbag2 MCAP bag under ``record_dir`` (topics ``/sim/poses``,
``/robot_<k>/cmd_wheels``, ``/trial/failures``, ``/trial/status``, ``/trial/result``) and appended
as one JSON line to ``record_dir/results.jsonl``, with the LD parameters that ran: the goal's
(``params_source: goal``) or, for a goal without them, those read from the LD nodes (``nodes``;
``params`` is None and ``params_by_robot`` lists them when the robots disagree).
"""
from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from std_msgs.msg import String

from flocking_interfaces.action import RunTrial
from flocking_interfaces.msg import CycleGo, FailureEvent, RobotOutcome, SimCycle, TrialStatus
from flocking_interfaces.srv import InjectFailure, Reposition, SetFailureRate
from ld_flocking.params import PARAM_NAMES, LDParams
from ld_flocking.spin import spin_nodes
from swarm_sim.sim_node import float_param, int_param, load_sized_world, stamp_ns, to_stamp

from .engine import MAX_TIMEOUT, SpecError, TrialSpec
from .recorder import TrialRecorder
from .stepper import TrialBook

RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
# No QoS-event handlers: each one is a waitable that the rclpy executor rebuilds on every wait.
QUIET_PUB = PublisherEventCallbacks(use_default_callbacks=False)
QUIET_SUB = SubscriptionEventCallbacks(use_default_callbacks=False)
LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
MSG_FIELDS = ("v", "n", "c", "m", "k0", "k1", "k2", "p")  # LdParameters fields in PARAM_NAMES order


def params_from_msg(msg) -> LDParams:
    """LDParams from an LdParameters message (raises ParameterError with the reason)."""
    return LDParams.from_mapping({name: getattr(msg, field) for name, field in zip(PARAM_NAMES, MSG_FIELDS)})


def parameter_messages(params: LDParams) -> list[ParameterMsg]:
    """SetParameters entries for the LD nodes (N is an integer parameter, the rest doubles)."""
    out = []
    for name, value in params.as_dict().items():
        if name == "N":
            pv = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=int(value))
        else:
            pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
        out.append(ParameterMsg(name=name, value=pv))
    return out


def params_from_values(values: list[ParameterValue]) -> dict[str, float]:
    """LD parameters from a GetParameters answer in PARAM_NAMES order (raises TrialError if one is unset)."""
    out = {}
    for name, value in zip(PARAM_NAMES, values):
        if value.type == ParameterType.PARAMETER_INTEGER:
            out[name] = float(value.integer_value)
        elif value.type == ParameterType.PARAMETER_DOUBLE:
            out[name] = float(value.double_value)
        else:
            raise TrialError(f"LD parameter {name} is not set on the node")
    return out


class TrialError(RuntimeError):
    """A trial could not be run (the simulator or an LD node did not answer)."""


class TrialManager(Node):
    """See the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__("trial_manager", **kwargs)
        self.declare_parameter("robots", 0, int_param("robots in the graph (0 = the world's count)", 0, 200))
        self.declare_parameter("world", "obs1", ParameterDescriptor(description="world of a goal that names none"))
        self.declare_parameter("dt", 0.1, float_param("sensory cycle (s of simulated time); as the simulator's", 0.01, 1.0))
        self.declare_parameter("theta", 0.0, float_param("failure probability per robot per failure period", 0.0, 1.0))
        self.declare_parameter("record_dir", "", ParameterDescriptor(
            description="folder for the trials' MCAP bags and results.jsonl ('' = record nothing)", read_only=True))
        self.declare_parameter("sim_timeout", 10.0, float_param(
            "abort a trial when the simulator sends no cycle for this many wall seconds", 0.1, 3600.0))
        self.declare_parameter("feedback_every", 10, int_param("action feedback and status every this many cycles", 1, 100000))
        self.robot_count = int(self.get_parameter("robots").value)
        self.dt = float(self.get_parameter("dt").value)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)

        self.go_pub = self.create_publisher(CycleGo, "/sim/go", RELIABLE, event_callbacks=QUIET_PUB)
        self.failure_pub = self.create_publisher(FailureEvent, "/trial/failures", RELIABLE, event_callbacks=QUIET_PUB)
        self.status_pub = self.create_publisher(TrialStatus, "/trial/status", RELIABLE, event_callbacks=QUIET_PUB)
        self.reject_pub = self.create_publisher(String, "~/rejected", RELIABLE, event_callbacks=QUIET_PUB)
        self.create_subscription(SimCycle, "/sim/cycle", self._on_cycle, RELIABLE, event_callbacks=QUIET_SUB)
        # Clients awaited inside callbacks answer in their own group (the default group is busy then).
        self.client_group = ReentrantCallbackGroup()
        self.sim_reposition = self.create_client(Reposition, "/swarm_sim/reposition", callback_group=self.client_group)
        self.create_service(Reposition, "/reposition", self._on_reposition)
        self.create_service(InjectFailure, "/inject_failure", self._on_inject)
        self.create_service(SetFailureRate, "/set_failure_rate", self._on_set_rate)
        self.robot_clients: dict[tuple[str, int], object] = {}
        for k in range(self._graph_robots(self.get_parameter("world").value)):  # made now: matched before use
            self._robot_client("set_parameters", k)
            self._robot_client("get_parameters", k)
        self.action = ActionServer(self, RunTrial, "/run_trial", execute_callback=self._execute,
                                   goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT)

        self.book: TrialBook | None = None
        self.busy = False  # a goal is accepted and not finished
        self.prev_x = self.prev_y = None
        self.injected: list[int] = []
        self.done: Future | None = None
        self.last_tick = 0.0
        # Taps only when recording (set at start-up, so they are matched before the first trial).
        self.recorder = TrialRecorder(self, self._graph_robots(self.get_parameter("world").value),
                                      taps=bool(self.get_parameter("record_dir").value))
        self.goal_handle = None
        self.trials = 0
        self.last_go: CycleGo | None = None
        self.rejections = 0  # numbers the messages on ~/rejected (a client skips repeats)

    # ------------------------------------------------------------------ validation
    def _robot_client(self, service: str, k: int):
        """The client of robot ``k``'s LD node ``set_parameters`` or ``get_parameters`` service."""
        key = (service, k)
        if key not in self.robot_clients:
            kind = SetParameters if service == "set_parameters" else GetParameters
            self.robot_clients[key] = self.create_client(kind, f"/robot_{k}/ld_node/{service}",
                                                         callback_group=self.client_group)
        return self.robot_clients[key]

    def _graph_robots(self, world_name: str) -> int:
        return self.robot_count or load_sized_world(world_name, 0).robots

    def validate_goal(self, goal: RunTrial.Goal) -> tuple[TrialSpec, object, str]:
        """The trial spec, world and world name of a goal; raises ValueError (WorldError, ParameterError, SpecError)."""
        name = goal.world or self.get_parameter("world").value
        world = load_sized_world(name, self.robot_count)
        if not math.isfinite(goal.theta) or not 0.0 <= goal.theta <= 1.0:
            raise SpecError(f"theta must be in [0, 1], got {goal.theta}")
        timeout = goal.timeout if goal.timeout != 0.0 else 600.0
        if not math.isfinite(timeout) or not 0.0 < timeout <= MAX_TIMEOUT:
            raise SpecError(f"timeout must be in (0, {MAX_TIMEOUT}] s (0 = 600 s), got {goal.timeout}")
        params = params_from_msg(goal.parameters) if goal.use_parameters else LDParams.default()
        spec = TrialSpec(params=params, theta=float(goal.theta), seed=int(goal.seed), timeout=float(timeout))
        return spec, world, name

    def _on_goal(self, goal: RunTrial.Goal) -> GoalResponse:
        reason = ""
        if self.busy:
            reason = "a trial is already running"
        else:
            try:
                self.validate_goal(goal)
            except (ValueError, OSError) as error:
                reason = str(error)
        if not reason:
            self.busy = True
            return GoalResponse.ACCEPT
        self.get_logger().warning(f"goal rejected: {reason}")
        self.rejections += 1
        self.reject_pub.publish(String(data=f"{self.rejections}: {reason}"))
        return GoalResponse.REJECT

    # ------------------------------------------------------------------ services
    async def _on_reposition(self, request: Reposition.Request, response: Reposition.Response) -> Reposition.Response:
        if self.busy:
            response.success = False
            response.message = "a trial is running: reposition refused"
            return response
        if not await self._service_ready(self.sim_reposition):
            response.success = False
            response.message = "the simulator's /swarm_sim/reposition service is not available"
            return response
        answer = await self.sim_reposition.call_async(request)
        response.success, response.message, response.poses = answer.success, answer.message, answer.poses
        return response

    def _on_inject(self, request: InjectFailure.Request, response: InjectFailure.Response) -> InjectFailure.Response:
        book = self.book
        n = book.n if book is not None else self.robot_count
        if n and request.robot_id >= n:
            response.success, response.message = False, f"robot {request.robot_id} does not exist (robots 0..{n - 1})"
        elif book is None:
            response.success, response.message = False, "no trial is running"
        elif book.failed[request.robot_id] or request.robot_id in self.injected:
            response.success, response.message = False, f"robot {request.robot_id} has already failed"
        else:
            self.injected.append(int(request.robot_id))
            response.success, response.message = True, f"robot {request.robot_id} fails at the next cycle"
        return response

    def _on_set_rate(self, request: SetFailureRate.Request, response: SetFailureRate.Response) -> SetFailureRate.Response:
        theta = request.theta
        if not math.isfinite(theta) or not 0.0 <= theta <= 1.0:
            response.success, response.message = False, f"theta must be in [0, 1], got {theta}"
            return response
        self.set_parameters([rclpy.parameter.Parameter("theta", value=float(theta))])
        if self.book is not None:
            self.book.spec = dataclasses.replace(self.book.spec, theta=float(theta))
        response.success, response.message = True, f"theta = {theta}" + (" (running trial and later ones)" if self.book else "")
        return response

    # ------------------------------------------------------------------ the trial
    async def _execute(self, goal_handle) -> RunTrial.Result:
        self.goal_handle = goal_handle
        result = RunTrial.Result()
        try:
            spec, world, name = self.validate_goal(goal_handle.request)
            if goal_handle.request.use_parameters:
                await self._set_ld_parameters(spec.params, world.robots)
                record = {"params_source": "goal", "params": spec.params.as_dict()}
            else:
                spec, record = await self._node_parameters(spec, world.robots)
            await self._run(goal_handle, spec, world, name, result, record)
        except (TrialError, ValueError, OSError) as error:
            result.message = str(error)
            self.get_logger().error(f"trial aborted: {error}")
            self._stop_sim()
            self.recorder.close()
            goal_handle.abort()
            return result
        finally:
            self.book = None
            self.busy = False
            self.injected = []
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.succeed()
        return result

    async def _call_robots(self, service: str, request, robots: int) -> list:
        """Call one LD-node parameter service on robots 0..robots-1 at once; their answers."""
        futures = []
        for k in range(robots):
            client = self._robot_client(service, k)
            if not await self._service_ready(client):
                raise TrialError(f"LD node of robot {k} is not available (/robot_{k}/ld_node/{service})")
            futures.append(client.call_async(request))
        return [await future for future in futures]

    async def _set_ld_parameters(self, params: LDParams, robots: int) -> None:
        request = SetParameters.Request(parameters=parameter_messages(params))
        for k, answer in enumerate(await self._call_robots("set_parameters", request, robots)):
            bad = [r.reason for r in answer.results if not r.successful]
            if bad:
                raise TrialError(f"robot {k} refused the LD parameters: {bad[0]}")

    async def _node_parameters(self, spec: TrialSpec, robots: int) -> tuple[TrialSpec, dict]:
        """A goal without parameters runs with the LD nodes' own: read them for the record.
        Unanimous nodes give ``params``; otherwise ``params`` is None and ``params_by_robot`` lists them."""
        answers = await self._call_robots("get_parameters", GetParameters.Request(names=list(PARAM_NAMES)), robots)
        by_robot = [params_from_values(list(a.values)) for a in answers]
        if all(p == by_robot[0] for p in by_robot):
            return dataclasses.replace(spec, params=LDParams.from_mapping(by_robot[0])), {
                "params_source": "nodes", "params": by_robot[0]}
        return spec, {"params_source": "nodes", "params": None, "params_by_robot": by_robot}

    async def _run(self, goal_handle, spec: TrialSpec, world, name: str, result: RunTrial.Result, record: dict) -> None:
        if not await self._service_ready(self.sim_reposition):
            raise TrialError("the simulator's /swarm_sim/reposition service is not available")
        record_dir = self.get_parameter("record_dir").value
        if record_dir:
            self.recorder.start(Path(record_dir), f"{world.name}_seed{spec.seed}")
        answer = await self.sim_reposition.call_async(Reposition.Request(seed=int(spec.seed), world=name))
        if not answer.success:
            raise TrialError(f"reposition failed: {answer.message}")
        poses = np.array([[p.position.x, p.position.y, 2.0 * math.atan2(p.orientation.z, p.orientation.w)]
                          for p in answer.poses.poses])
        if poses.shape[0] != world.robots:
            raise TrialError(f"the simulator has {poses.shape[0]} robots, the trial needs {world.robots}")
        self.trials += 1
        book = TrialBook(world, spec, self.dt)
        book.mark_start(poses)
        self.prev_x = poses[:, 0].copy()
        self.prev_y = poses[:, 1].copy()
        self.done = Future()
        self.book = book
        self.start_ns = stamp_ns(answer.poses.header.stamp)
        self.wall_start = time.perf_counter()
        self._begin(poses, stamp_ns(answer.poses.header.stamp), 0)
        self.last_tick = time.perf_counter()
        watchdog = self.create_timer(0.2, self._check_sim, clock=self.steady)
        try:
            message = await self.done
        finally:
            self.destroy_timer(watchdog)
        if message:
            raise TrialError(message)
        wall = time.perf_counter() - self.wall_start
        outcome = book.result()
        result.t, result.d, result.i, result.cost = outcome.T, outcome.D, outcome.I, outcome.C
        result.completed, result.failures = outcome.completed, outcome.failures
        for k in range(book.n):
            failed_at, entered_at = outcome.failed_at[k], outcome.entered_at[k]
            result.robots.append(RobotOutcome(
                robot_id=k, failed=bool(np.isfinite(failed_at)), failure_time=float(failed_at) if np.isfinite(failed_at) else -1.0,
                reached_goal=bool(np.isfinite(entered_at)), goal_time=float(entered_at) if np.isfinite(entered_at) else -1.0,
                path_length=float(outcome.path_length[k])))
        if goal_handle.is_cancel_requested:
            result.message = "canceled"
        summary = {"world": world.name, "seed": int(spec.seed), "theta": spec.theta, "timeout": spec.timeout,
                   **record, "T": outcome.T, "D": outcome.D, "I": outcome.I, "C": outcome.C,
                   "completed": outcome.completed, "failures": outcome.failures, "cycles": book.step,
                   "wall_s": wall, "realtime_factor": outcome.T / wall if wall > 0 else 0.0,
                   "failed_at": [None if not np.isfinite(v) else float(v) for v in outcome.failed_at],
                   "entered_at": [None if not np.isfinite(v) else float(v) for v in outcome.entered_at],
                   "message": result.message}
        self._publish_status(book, running=False)
        if self.recorder.recording:
            await self._sleep(0.3)  # the last commands and poses are still on their way
            result.bag_path = self.recorder.finish(summary)
            summary["bag_path"] = result.bag_path
            with open(Path(record_dir) / "results.jsonl", "a", encoding="utf-8") as handle:
                handle.write(json.dumps(summary) + "\n")

    def _begin(self, poses_xy: np.ndarray, stamp: int, cycle: int) -> None:
        """Failures due at this cycle (injected, then random), spread, and /sim/go."""
        book = self.book
        failed = []
        for robot in self.injected:
            if book.fail(robot):
                failed.append(robot)
                self._announce(robot, "injected", stamp)
        self.injected = []
        for robot in book.begin_cycle(poses_xy):
            failed.append(robot)
            self._announce(robot, "random", stamp)
        self._go(stamp, cycle, failed, False)

    def _go(self, stamp: int, cycle: int, failed: list[int], stop: bool) -> None:
        go = CycleGo(cycle=cycle, failed=failed, stop=stop)
        go.header.stamp = to_stamp(stamp)
        self.last_go = go
        self.go_pub.publish(go)

    def _announce(self, robot: int, cause: str, stamp: int) -> None:
        event = FailureEvent(robot_id=robot, cause=cause)
        event.header.stamp = to_stamp(stamp)
        self.failure_pub.publish(event)

    def _on_cycle(self, msg: SimCycle) -> None:
        book = self.book
        if book is None or self.done is None or self.done.done():
            return
        stamp = stamp_ns(msg.header.stamp)
        if stamp != self.start_ns + msg.cycle * int(round(self.dt * 1e9)):
            return  # stale: another trial's tick
        if msg.cycle == book.step and self.last_go is not None:
            self.go_pub.publish(self.last_go)  # the simulator ticked again: our answer was lost
            return
        if msg.cycle != book.step + 1:
            return
        self.last_tick = time.perf_counter()
        for robot in msg.stopped:
            book.fail(int(robot))
        x = np.frombuffer(msg.x, dtype=np.float64)
        y = np.frombuffer(msg.y, dtype=np.float64)
        before = np.stack([self.prev_x, self.prev_y], axis=1)
        after = np.stack([x, y], axis=1)
        finished = book.end_cycle(before, after)
        self.prev_x, self.prev_y = x, y
        if book.step % int(self.get_parameter("feedback_every").value) == 0 or finished:
            self._publish_status(book, running=not finished)
        if finished or (self.goal_handle is not None and self.goal_handle.is_cancel_requested):
            self._go(stamp, msg.cycle, [], True)
            self.done.set_result("")
            return
        self._begin(after, stamp, msg.cycle)

    def _publish_status(self, book: TrialBook, running: bool) -> None:
        working = int(book.n - book.failed.sum())
        status = TrialStatus(sim_time=book.step * self.dt, robots_in_goal=int(book.entered.sum()),
                             failures=int(book.failed.sum()), working=working, running=running)
        status.header.stamp = to_stamp(self.start_ns + book.step * int(round(self.dt * 1e9)))
        self.status_pub.publish(status)
        if self.goal_handle is not None and running:
            self.goal_handle.publish_feedback(RunTrial.Feedback(
                sim_time=status.sim_time, robots_in_goal=status.robots_in_goal, failures=status.failures, working=working))

    def _check_sim(self) -> None:
        if self.done is None or self.done.done():
            return
        limit = float(self.get_parameter("sim_timeout").value)
        if time.perf_counter() - self.last_tick > limit:
            self.done.set_result(f"the simulator sent no cycle for {limit:g} s (cycle {self.book.step})")

    def _stop_sim(self) -> None:
        if self.book is not None:
            self._go(self.start_ns + self.book.step * int(round(self.dt * 1e9)), self.book.step, [], True)

    async def _service_ready(self, client, timeout: float = 10.0) -> bool:
        """Whether a service answers, waiting up to ``timeout`` wall seconds for discovery."""
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                return False
            await self._sleep(0.05)
        return True

    async def _sleep(self, seconds: float) -> None:
        future = Future()
        timer = self.create_timer(seconds, lambda: future.done() or future.set_result(None), clock=self.steady)
        try:
            await future
        finally:
            self.destroy_timer(timer)


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    return spin_nodes([TrialManager()])


if __name__ == "__main__":
    sys.exit(main())
