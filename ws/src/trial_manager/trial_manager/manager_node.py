"""``trial_manager`` node: runs, scores and records trials through the simulator and the LD nodes.

Serves the ``/run_trial`` action (``RunTrial``), ``/reposition`` (forwarded to the simulator's
``/swarm_sim/reposition`` while no trial runs), ``/inject_failure`` and ``/set_failure_rate``.
The task rules are the core's ``flocking_core.trial.book.TrialBook``, applied on every ``/sim/cycle``
tick by ``trial_manager.cycle.CycleDriver``.

A goal with an unknown world, a theta outside [0, 1], a bad seed/timeout or bad LD parameters is
rejected (``trial_manager.goal``), and so is every goal while a trial runs (one trial at a time); the
reason is logged and published on ``/trial_manager/rejected`` (std_msgs/String, "<number> <goal id>: <reason>",
``trial_manager.goal_server``), since an action rejection carries no text. Every goal gets an answer.
Each goal carries its own theta: ``/set_failure_rate`` changes the failure rate of the running trial
from its next failure period on, and is refused when no trial runs (or theta is outside [0, 1]).
Each trial is recorded as a rosbag2 MCAP bag under ``record_dir`` (topics ``/sim/poses``,
``/robot_<k>/cmd_wheels``, ``/trial/failures``, ``/trial/status``, ``/trial/result``) and appended
as one JSON line to ``record_dir/results.jsonl``, with the LD parameters that ran: the goal's
(``params_source: goal``) or, for a goal without them, those read from the LD nodes (``nodes``;
``params`` is None and ``params_by_robot`` lists them when the robots disagree).
While a trial runs ``/trial/status`` goes out at least once per wall second (a steady heartbeat).
A trial that this manager never finished (it was killed) is reported by the next one at start-up
(``trial_manager.interrupted``): a warning, an aborted line in ``results.jsonl`` and the same JSON
on ``/trial_manager/aborted`` (std_msgs/String, transient local: a late client still reads it).
"""
from __future__ import annotations

import json
import math
import sys
import traceback
from pathlib import Path
from typing import Any

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from flocking_core.trial.book import TrialBook
from flocking_core.trial.spec import TrialSpec
from flocking_core.world.layout import World, load_world
from flocking_interfaces.action import RunTrial
from flocking_interfaces.srv import InjectFailure, Reposition, SetFailureRate
from flocking_ros.adapter import (
    ROBOT_POSES,
    float_range,
    int_range,
    text,
)
from flocking_ros.spin import run_node
from flocking_ros.trial_tag import MAX_STAMP_SKEW

from .announce import TrialAnnouncer, new_trial_id
from .cycle import STALL_HELP, CycleDriver
from .errors import TrialError
from .fleet_state import FleetState
from .goal import allowed_world, spec_from_goal, with_failure_rate
from .goal_server import INTERRUPTED_GOAL, GoalServer, goal_hex
from .interrupted import default_state_dir
from .ld_params import LdNodeParameters
from .ledger import TrialLedger, aborted_record
from .record import fill_result, trial_summary
from .recorder import TrialRecorder
from .start import make_driver, to_start
from .truth import TRUTH_KEYS, tracking_json
from .waiting import SteadyWait
from .warm import warm_kernels

RECORD_DRAIN = 0.3  # s (wall) to wait after a trial for its last commands and poses to reach the recorder
HEARTBEAT_PERIOD = 0.25  # s (wall) between two heartbeat checks (status at least every cycle.HEARTBEAT s)


class TrialManager(Node):
    """See the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("trial_manager", **kwargs)
        self._declare_parameters()
        self.robot_count = int(self.get_parameter("robots").value)
        self.dt = float(self.get_parameter("dt").value)
        self.wait = SteadyWait(self)
        robots = self._graph_robots(self.get_parameter("world").value)
        warm_kernels(self, robots)  # numba compiles or loads the trial's kernels now, not in a callback
        self.cycles = CycleDriver(self, self.dt, self.wait, robots)
        self.announcer = TrialAnnouncer(self)
        self.ledger = TrialLedger(self, self.get_parameter("record_dir").value, self.get_parameter("state_dir").value)
        interrupted_goal = self.ledger.report_interrupted()
        # Clients awaited inside callbacks answer in their own group (the default group is busy then).
        group = ReentrantCallbackGroup()
        self.sim_reposition = self.create_client(Reposition, "/swarm_sim/reposition", callback_group=group)
        self.create_service(Reposition, "/reposition", self._on_reposition)
        self.create_service(InjectFailure, "/inject_failure", self._on_inject)
        self.create_service(SetFailureRate, "/set_failure_rate", self._on_set_rate)
        self.ld_nodes = LdNodeParameters(self, group, self.wait, robots)
        self.driver = make_driver(self, robots)
        self.action = GoalServer(self, RunTrial, "/run_trial", self._execute, self._on_goal)
        if interrupted_goal:  # a client resending the interrupted trial's goal gets this, not a second trial
            self.action.decided[interrupted_goal] = INTERRUPTED_GOAL
        self.busy = False  # a goal is accepted and not finished
        self.accepted: dict[str, tuple[TrialSpec, World, str]] = {}  # goal id (hex) -> its parsed goal, until run
        self.fleet = FleetState(self, robots)  # /fleet/command: kept for late robots; no trial while stopped
        # Taps only when recording (set at start-up, so they are matched before the first trial).
        self.recorder = TrialRecorder(self, robots, taps=bool(self.get_parameter("record_dir").value))
        self.trials = 0  # trials started
        self.theta_changes: list[tuple[float, float]] = []  # SetFailureRate during the running trial: (s, theta)

    def _declare_parameters(self) -> None:
        self.declare_parameter("robots", 0, int_range("robots in the graph (0 = the world's count)", 0, 200))
        self.declare_parameter("world", "obs1", text("world of a goal that names none"))
        self.worlds_dir = self.declare_parameter("worlds_dir", "", text("goals' world files", read_only=True)).value
        self.declare_parameter("dt", 0.1, float_range("sensory cycle (s of simulated time); as the simulator's",
                                                      0.01, 1.0))
        self.declare_parameter("record_dir", "", text(
            "folder for the trials' MCAP bags and results.jsonl ('' = record nothing)", read_only=True))
        self.declare_parameter("sim_timeout", 10.0, float_range(
            "abort a trial when the simulator sends no cycle for this many wall seconds", 0.1, 3600.0))
        self.declare_parameter("contact_timeout", 3.0, float_range(
            "fail a working robot whose LD node sent no RobotStatus for this many wall s (cause lost contact; "
            "0 = never; only robots heard from since start-up)", 0.0, 3600.0))
        self.declare_parameter("max_stamp_skew", MAX_STAMP_SKEW, float_range(
            "refuse (and count) /robot_poses frames stamped further than this many s from this node's clock",
            0.1, 1e6, read_only=True))
        self.declare_parameter("lost_timeout", 1.0, float_range(
            "fail a working robot the pose source has not seen for this many s of frame time (cause lost)", 0.05,
            600.0))
        self.declare_parameter("stall_timeout", 0.0, float_range(STALL_HELP, 0.0, 600.0))
        self.declare_parameter("reposition", "teleport", text(
            "how robots get to a trial's start poses: teleport (the simulator places them) or drive (driven there "
            "from the tracked poses: a lab, or the simulator in real time with sensing tracker)", read_only=True))
        self.declare_parameter("reposition_timeout", 90.0, float_range(
            "drive: give up when the robots are not at their start poses after this many s of frame time", 1.0,
            3600.0))
        self.declare_parameter("reposition_latency", 0.3, float_range(
            "drive: s from a command leaving to a tracked pose that shows it (camera, tracker, network); driving "
            "predicts the poses on by this much (0.3 s held 0-0.3 s of real delay)", 0.0, 2.0))
        self.declare_parameter("robot_model", "moorebot", text("robot model name or YAML path (drive: its base)",
                                                               read_only=True))
        self.declare_parameter("feedback_every", 10, int_range(
            "action feedback and status every this many cycles", 1, 100000))
        self.declare_parameter("state_dir", default_state_dir(), text(
            "folder of the running-trial marker when record_dir is not set", read_only=True))

    def _graph_robots(self, world_name: str) -> int:
        return self.robot_count or load_world(world_name).robots

    # ------------------------------------------------------------------ goals and services
    def _on_goal(self, goal: RunTrial.Goal) -> str:
        """Why ``goal`` is rejected: its fault, else a running trial ("" = accepted: busy until it ends).

        The one parse of a goal: an accepted goal's spec, world and name are kept by its id for ``_execute``.
        """
        try:
            parsed = spec_from_goal(goal, self.get_parameter("world").value, self.robot_count, self.worlds_dir)
        except (ValueError, OSError) as error:
            return str(error)
        if self.busy:
            return "a trial is already running"
        if self.fleet.refusal():
            return self.fleet.refusal()
        self.busy = True
        self.accepted[self.action.judging] = parsed
        return ""

    async def _on_reposition(self, request: Reposition.Request, response: Reposition.Response) -> Reposition.Response:
        response.success = False
        try:
            request.world = allowed_world(request.world, self.worlds_dir)[0] if request.world else ""
        except ValueError as error:
            response.message = str(error)
            return response
        if self.busy:
            response.message = "a trial is running: reposition refused"
        elif not await self.wait.service_ready(self.sim_reposition):
            response.message = "the simulator's /swarm_sim/reposition service is not available"
        else:
            try:
                answer = (await self.wait.call([self.sim_reposition], request, timeout=10.0))[0]
                response.success, response.message, response.poses = answer.success, answer.message, answer.poses
            except TimeoutError as error:
                response.message = f"the simulator does not answer: {error}"
        return response

    def _on_inject(self, request: InjectFailure.Request, response: InjectFailure.Response) -> InjectFailure.Response:
        response.success, response.message = self.cycles.inject(request.robot_id, self.robot_count)
        return response

    def _on_set_rate(self, request: SetFailureRate.Request,
                     response: SetFailureRate.Response) -> SetFailureRate.Response:
        book = self.cycles.book
        try:
            spec = with_failure_rate(book.spec if book is not None else None, request.theta)
        except ValueError as error:
            response.success, response.message = False, str(error)
            return response
        assert book is not None
        book.spec = spec
        self.theta_changes.append((book.step * self.dt, spec.theta))
        response.success = True
        response.message = f"theta = {spec.theta} for the running trial, from its next failure period"
        return response

    # ------------------------------------------------------------------ the trial
    async def _execute(self, goal_handle: Any) -> RunTrial.Result:
        result = RunTrial.Result()
        request, default_world = goal_handle.request, self.get_parameter("world").value
        trial = new_trial_id()
        self.ledger.mark_running(request, default_world, trial, goal_hex(goal_handle.goal_id))
        heartbeat = self.wait.timer(HEARTBEAT_PERIOD, self.cycles.heartbeat)
        try:
            spec, world, name = self.accepted.pop(goal_hex(goal_handle.goal_id))  # parsed when accepted
            if request.use_parameters:
                await self.ld_nodes.set(spec.params, world.robots)
                record = {"params_source": "goal", "params": spec.params.as_dict()}
            else:
                spec, record = await self.ld_nodes.read(spec, world.robots)
            await self._run(goal_handle, spec, world, name, result, record, trial)
        except Exception as error:  # noqa: BLE001 - every trial that started leaves a record (SPEC section 7)
            if not isinstance(error, (TrialError, ValueError, OSError)):
                self.get_logger().error(f"internal error in the trial: {traceback.format_exc()}")
            self._abort(goal_handle, result, aborted_record(request, default_world, trial, str(error) or repr(error),
                                                            self.ledger.started_at))
            return result
        finally:
            self.announcer.end()
            self.destroy_timer(heartbeat)
            self.cycles.clear()
            self.ledger.unmark()
            self.busy = False
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.succeed()
        return result

    def _abort(self, goal_handle: Any, result: RunTrial.Result, record: dict[str, Any]) -> None:
        """End an accepted goal that could not run to its end: the abort, its bag and its record."""
        result.message = record["message"]
        nan = math.nan  # an aborted trial has no score: never read as one that scored 0
        result.t = result.d = result.i = result.cost = result.true_t = result.true_d = result.true_i = nan
        result.true_cost = nan
        self.get_logger().error(f"trial aborted: {result.message}")
        self.cycles.stop_sim()
        if self.recorder.recording:
            result.bag_path = record["bag_path"] = self.recorder.abort(record)
        self.ledger.aborted(record)
        goal_handle.abort()

    def _pose_source(self) -> str:
        """Return the node(s) publishing the poses the trial is scored from."""
        return ",".join(sorted({info.node_name for info in self.get_publishers_info_by_topic(ROBOT_POSES)}))

    async def _run(self, goal_handle: Any, spec: TrialSpec, world: World, name: str, result: RunTrial.Result,
                   record: dict[str, Any], trial: int) -> None:
        """Run one validated trial (id ``trial``): announce it, reposition, drive it, score it, record it."""
        record_dir = self.get_parameter("record_dir").value
        if record_dir:
            self.recorder.start(Path(record_dir), f"{world.name}_seed{spec.seed}")
        self.announcer.begin(trial, world.name, spec.seed, world.robots)
        start_ns, placed, reposition = await to_start(self, spec, world, name)
        self.fleet.check()  # a fleet stop came while the trial was set up
        self.trials += 1
        book = TrialBook(world, spec, self.dt)
        self.theta_changes = []
        wall = await self.cycles.drive(book, start_ns, goal_handle, placed, trial)
        self.announcer.end()  # at once: the LD nodes going stale now is the trial's normal end
        outcome = book.result()
        clamped, rejected, causes = self.cycles.clamped, self.cycles.rejected, self.cycles.failures.causes
        fill_result(result, outcome, clamped, rejected, causes)
        canceled = goal_handle.is_cancel_requested
        result.message = "; ".join((["canceled"] if canceled else []) + self.cycles.source.notes()
                                   + self.cycles.failures.notes() + self.cycles.contact.notes)
        truth, tracking = self.cycles.truth.result(), await self.cycles.truth.tracking_in_thread(self.wait)
        result.pose_source, result.reposition = self._pose_source(), json.dumps(reposition)
        result.true_t, result.true_d, result.true_i, result.true_cost = (truth[k] for k in TRUTH_KEYS)
        result.tracking = tracking_json(tracking)
        summary = trial_summary(world.name, spec, record, outcome, book.step, wall, result.message,
                                self.theta_changes, clamped, rejected)
        summary.update(trial_id=trial, started_at=self.ledger.started_at,
                       status="cancelled" if canceled else "completed" if outcome.completed else "timed out")
        summary.update(pose_source=result.pose_source, failure_causes=causes, reposition=reposition,
                       tracking=tracking, **{k: (None if math.isnan(v) else v) for k, v in truth.items()})
        self.cycles.publish_status(book, running=False)
        if self.recorder.recording:
            await self.wait.sleep(RECORD_DRAIN)  # the last commands and poses are still on their way
            result.bag_path = self.recorder.finish(summary)
            summary["bag_path"] = result.bag_path
        self.ledger.append(summary)


def main(args: list[str] | None = None) -> int:
    """Run the trial manager node until Ctrl-C; exit status 2 on a bad parameter or world."""
    return run_node("trial_manager", TrialManager, args)


if __name__ == "__main__":
    sys.exit(main())
