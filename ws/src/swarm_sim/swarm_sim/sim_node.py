"""``swarm_sim`` node: one world, one physics backend, and the overhead tracker's emulated sensing.

Publishes ``/clock``, per robot ``/robot_<k>/{range_bearing, goal_bearing, ir, odom}`` (sensor QoS),
ground-truth ``/sim/poses`` (PoseArray) and the lockstep tick ``/sim/cycle``; subscribes to
``/robot_<k>/cmd_wheels`` and to the trial manager's ``/sim/go``; serves ``/swarm_sim/reposition``.

One cycle (the order of ``trial_manager.stepper.run_stepped_trial``):
  1. ``/sim/go`` for the cycle arrives (the trial manager applied failures and the spread);
  2. sense (``emulate_range_bearing`` + the backend's IR) and publish every robot's inputs;
  3. collect the commands of the working robots (lockstep: wait for all of them; real time: take
     the latest at the next wall tick);
  4. step the backend, publish ``/clock``, ``/sim/poses`` and ``/sim/cycle``.
Watchdog: in lockstep a working robot whose command has not come ``watchdog_timeout`` wall seconds
after its inputs were published is stopped for good and reported in ``SimCycle.stopped`` (the
trial goes on); in real time a robot without a command for ``watchdog_timeout`` s gets zero wheels.
"""
from __future__ import annotations

import array
import dataclasses
import json
import math
import sys
import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String

from ld_flocking.params import PARAM_BOUNDS
from flocking_interfaces.msg import (CycleGo, FailureEvent, GoalBearing, IrReadings, Odometry2D, RangeBearingArray, SimCycle,
                                     WheelSpeeds)
from flocking_interfaces.srv import Reposition
from ld_flocking.spin import spin_nodes

from .backends import BACKENDS, make_backend
from .geometry import start_poses
from .sensors import emulate_range_bearing
from .world import WorldError, load_robot, load_world

SENSOR_RANGE = PARAM_BOUNDS["M"][1]  # m: the emulated sensor's reach, as trial_manager.engine.SENSOR_RANGE
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
# No QoS-event handlers: each one is a waitable that the rclpy executor rebuilds on every wait.
QUIET_PUB = PublisherEventCallbacks(use_default_callbacks=False)
QUIET_SUB = SubscriptionEventCallbacks(use_default_callbacks=False)
MODES = ("lockstep", "realtime")


def float_param(description: str, low: float, high: float) -> ParameterDescriptor:
    return ParameterDescriptor(description=description,
                               floating_point_range=[FloatingPointRange(from_value=low, to_value=high)])


def int_param(description: str, low: int, high: int) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, integer_range=[IntegerRange(from_value=low, to_value=high, step=1)])


def stamp_ns(stamp: Time) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def to_stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def load_sized_world(name: str, robots: int):
    """The world ``name`` with its robot count replaced by ``robots`` (0 = the world's own)."""
    world = load_world(name)
    if robots and robots != world.robots:
        world = dataclasses.replace(world, robots=robots)
    return world


class SimNode(Node):
    """The simulator: see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__("swarm_sim", **kwargs)
        self.declare_parameter("world", "obs1", ParameterDescriptor(
            description="world name or YAML path (a Reposition request may change it)", read_only=True))
        self.declare_parameter("robots", 0, int_param("robots in the graph (0 = the world's count)", 0, 200))
        self.declare_parameter("backend", "batch", ParameterDescriptor(
            description=f"physics backend: {' or '.join(BACKENDS)}", read_only=True))
        self.declare_parameter("robot_model", "moorebot", ParameterDescriptor(description="robot model name or YAML path",
                                                                              read_only=True))
        self.declare_parameter("dt", 0.1, float_param("sensory cycle (s of simulated time)", 0.01, 1.0))
        self.declare_parameter("mode", "lockstep", ParameterDescriptor(
            description="lockstep (wait for every working robot's command, as fast as they answer) or realtime"))
        self.declare_parameter("watchdog_timeout", 2.0, float_param(
            "a robot whose command is this late (wall s) is stopped by the watchdog", 0.01, 600.0))
        self.declare_parameter("resend_after", 0.25, float_param(
            "lockstep: re-publish a late robot's inputs after this many wall seconds", 0.001, 600.0))
        self.declare_parameter("clock_period", 0.02, float_param(
            "publish /clock at most once per this many wall seconds (and at every trial start); 0 = every cycle",
            0.0, 10.0))
        self.declare_parameter("range_noise", 0.0, float_param("std of Gaussian range noise (m)", 0.0, 10.0))
        self.declare_parameter("bearing_noise", 0.0, float_param("std of Gaussian bearing noise (rad)", 0.0, math.pi))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        value = self.get_parameter
        self.backend_name = value("backend").value
        if self.backend_name not in BACKENDS:
            raise ValueError(f"unknown backend '{self.backend_name}' (known: {', '.join(BACKENDS)})")
        self.robot_count = int(value("robots").value)
        self.dt = float(value("dt").value)
        self.dt_ns = int(round(self.dt * 1e9))
        self.mode = value("mode").value
        if self.mode not in MODES:
            raise ValueError(f"unknown mode '{self.mode}' (known: {', '.join(MODES)})")
        self.robot = load_robot(value("robot_model").value)
        self.world_arg = value("world").value
        self.world = load_sized_world(self.world_arg, self.robot_count)
        self.n = self.world.robots
        self.physics = make_backend(self.backend_name, self.world, self.robot, self.dt)
        self.ir_angles = array.array("d", self.robot.ir_angle_array().tobytes())

        self.clock_pub = self.create_publisher(ClockMsg, "/clock", 10, event_callbacks=QUIET_PUB)
        self.poses_pub = self.create_publisher(PoseArray, "/sim/poses", RELIABLE, event_callbacks=QUIET_PUB)
        self.cycle_pub = self.create_publisher(SimCycle, "/sim/cycle", RELIABLE, event_callbacks=QUIET_PUB)
        self.failure_pub = self.create_publisher(FailureEvent, "/trial/failures", RELIABLE, event_callbacks=QUIET_PUB)
        self.stats_pub = self.create_publisher(String, "~/stats", RELIABLE, event_callbacks=QUIET_PUB)
        self.create_subscription(CycleGo, "/sim/go", self._on_go, RELIABLE, event_callbacks=QUIET_SUB)
        self.create_service(Reposition, "~/reposition", self._on_reposition)
        self._make_robot_io()

        self.sim_ns = 0  # simulated time (ns), monotonic across trials
        self.running = False  # a trial is in progress
        self.waiting_go = False
        self.cycle = 0
        self.seed = 0
        self.range_noise = 0.0
        self.bearing_noise = 0.0
        self.trial_start_ns = 0
        self.go_wait_since = 0.0
        self.last_tick = SimCycle()
        self.failed = np.zeros(self.n, dtype=np.bool_)
        self.wheels = np.zeros((self.n, 2))
        self.pending: set[int] = set()
        self.stopped: list[int] = []
        self.published_at = 0.0  # perf_counter of the current cycle's sensor publication
        self.resent = False
        self.last_cmd = np.zeros(self.n)  # realtime: wall time of each robot's latest command
        self.latencies: list[float] = []  # s, sensor publication to command reception
        self.cycles_run = 0
        self.go_waits: list[float] = []  # s, SimCycle published to CycleGo received (the trial manager's turn)
        self.cmd_phases: list[float] = []  # s, inputs published to the last command received (the LD nodes' turn)
        self.watchdog_stops = 0
        self.clock_period = float(value("clock_period").value)
        self.clock_sent = 0.0  # perf_counter of the last /clock
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._publish_clock()
        period = self.dt if self.mode == "realtime" else min(0.05, float(value("resend_after").value))
        self.create_timer(period, self._on_timer, clock=self.steady)
        self.get_logger().info(f"world {self.world.name}, {self.n} robots, backend {self.backend_name}, "
                               f"{self.mode}, dt {self.dt} s")

    # ------------------------------------------------------------------ set-up
    def _make_robot_io(self) -> None:
        self.rb_pubs, self.goal_pubs, self.ir_pubs, self.odom_pubs = [], [], [], []
        self.rb_msgs, self.goal_msgs, self.ir_msgs, self.odom_msgs = [], [], [], []
        for k in range(self.n):
            ns = f"/robot_{k}"
            frame = f"robot_{k}/base_link"
            self.rb_pubs.append(self.create_publisher(RangeBearingArray, f"{ns}/range_bearing", qos_profile_sensor_data, event_callbacks=QUIET_PUB))
            self.goal_pubs.append(self.create_publisher(GoalBearing, f"{ns}/goal_bearing", qos_profile_sensor_data, event_callbacks=QUIET_PUB))
            self.ir_pubs.append(self.create_publisher(IrReadings, f"{ns}/ir", qos_profile_sensor_data, event_callbacks=QUIET_PUB))
            self.odom_pubs.append(self.create_publisher(Odometry2D, f"{ns}/odom", qos_profile_sensor_data, event_callbacks=QUIET_PUB))
            self.create_subscription(WheelSpeeds, f"{ns}/cmd_wheels", lambda msg, k=k: self._on_command(k, msg), RELIABLE, event_callbacks=QUIET_SUB)
            rb = RangeBearingArray()
            rb.header.frame_id = frame
            goal = GoalBearing()
            goal.header.frame_id = frame
            ir = IrReadings()
            ir.header.frame_id = frame
            ir.angle = self.ir_angles
            ir.min_range = float(self.robot.ir_min_range)
            ir.max_range = float(self.robot.ir_max_range)
            odom = Odometry2D()
            odom.header.frame_id = "odom"
            goal.has_vector = True
            self.rb_msgs.append(rb)
            self.goal_msgs.append(goal)
            self.ir_msgs.append(ir)
            self.odom_msgs.append(odom)
        self.pose_array = PoseArray()
        self.pose_array.header.frame_id = "world"
        self.pose_array.poses = [Pose() for _ in range(self.n)]

    def _on_set_parameters(self, params) -> SetParametersResult:
        for param in params:
            if param.name == "mode" and param.value not in MODES:
                return SetParametersResult(successful=False, reason=f"mode must be one of {', '.join(MODES)}")
            if param.name in ("robots", "dt"):
                return SetParametersResult(successful=False, reason=f"{param.name} is fixed when the simulator starts")
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ trial control
    def _on_reposition(self, request: Reposition.Request, response: Reposition.Response) -> Reposition.Response:
        try:
            if request.world and request.world != self.world_arg:
                world = load_sized_world(request.world, self.robot_count or self.n)
                if world.robots != self.n:
                    raise WorldError(f"world '{request.world}' has {world.robots} robots, the graph has {self.n}")
                self.physics = make_backend(self.backend_name, world, self.robot, self.dt)
                self.world = world
                self.world_arg = request.world
            if request.seed < 0:
                raise ValueError(f"seed must be non-negative, got {request.seed}")
            poses = start_poses(self.world, self.robot, int(request.seed))
        except (WorldError, ValueError, OSError) as error:
            response.success = False
            response.message = str(error)
            return response
        self.physics.reset(poses)
        self.latencies = []
        self.watchdog_stops = 0
        self.seed = int(request.seed)
        self.range_noise = float(self.get_parameter("range_noise").value)
        self.bearing_noise = float(self.get_parameter("bearing_noise").value)
        self.failed[:] = False
        self.wheels[:] = 0.0
        self.cycle = 0
        self.pending.clear()
        self.stopped = []
        self.sim_ns += self.dt_ns  # a new trial starts one cycle after the last one ended
        self.trial_start_ns = self.sim_ns
        self.running = True
        self.waiting_go = True
        self.go_wait_since = time.perf_counter()
        self.last_tick = SimCycle(cycle=0)
        self.last_tick.header.stamp = to_stamp(self.sim_ns)
        self.last_cmd[:] = time.perf_counter()
        self._publish_clock()
        self._fill_pose_array(poses)
        self.poses_pub.publish(self.pose_array)
        response.success = True
        response.message = f"{self.n} robots placed in the start area of {self.world.name} (seed {self.seed})"
        response.poses = self.pose_array
        return response

    def _on_go(self, msg: CycleGo) -> None:
        if not self.running:
            return
        stamp = stamp_ns(msg.header.stamp)
        if self.mode == "realtime":
            if stamp < self.trial_start_ns:
                return  # an earlier trial's
        elif stamp != self.sim_ns or msg.cycle != self.cycle:
            return  # stale (an earlier trial or cycle)
        for robot in msg.failed:
            if robot < self.n and not self.failed[robot]:
                self.failed[robot] = True
                self.physics.set_failed(int(robot))
        if msg.stop:
            self.running = False
            self.waiting_go = False
            self._publish_stats()
            return
        if not self.waiting_go:
            return  # real time: failures only
        self.waiting_go = False
        self.go_waits.append(time.perf_counter() - self.go_wait_since)
        self._sense_and_publish()
        if self.mode == "lockstep":
            self.pending = {i for i in range(self.n) if not self.failed[i]}
            if not self.pending:
                self._step()

    # ------------------------------------------------------------------ one cycle
    def _sense_and_publish(self, only: set[int] | None = None) -> None:
        poses = self.physics.poses()
        readings = emulate_range_bearing(poses, SENSOR_RANGE, self.world.goal_centre, self.range_noise,
                                         self.bearing_noise, self.seed, self.cycle)
        ir = self.physics.ir_readings()
        stamp = to_stamp(self.sim_ns)
        xs, ys, headings = poses[:, 0].tolist(), poses[:, 1].tolist(), poses[:, 2].tolist()
        if only is None:  # a re-send keeps the cycle's publication time (watchdog, latencies)
            self.published_at = time.perf_counter()
        self.resent = only is not None
        for i, (_, ranges, bear_x, bear_y, gx, gy) in enumerate(readings):
            if only is not None and i not in only:
                continue
            rb = self.rb_msgs[i]
            rb.header.stamp = stamp
            rb.cycle = self.cycle
            rb.range = array.array("d", ranges.tobytes())
            rb.bearing = array.array("d", np.arctan2(bear_y, bear_x).tobytes())
            rb.bearing_x = array.array("d", bear_x.tobytes())
            rb.bearing_y = array.array("d", bear_y.tobytes())
            goal = self.goal_msgs[i]
            goal.header.stamp = stamp
            goal.bearing = math.atan2(gy, gx)
            goal.x = gx
            goal.y = gy
            irm = self.ir_msgs[i]
            irm.header.stamp = stamp
            irm.range = array.array("d", ir[i].tobytes())
            odom = self.odom_msgs[i]
            odom.header.stamp = stamp
            odom.x = xs[i]
            odom.y = ys[i]
            odom.heading = headings[i]
            self.odom_pubs[i].publish(odom)
            self.ir_pubs[i].publish(irm)
            self.goal_pubs[i].publish(goal)
            self.rb_pubs[i].publish(rb)

    def _on_command(self, robot: int, msg: WheelSpeeds) -> None:
        if not self.running:
            return
        if self.mode == "realtime":
            if not self.failed[robot]:
                self.wheels[robot, 0] = msg.left
                self.wheels[robot, 1] = msg.right
                self.last_cmd[robot] = time.perf_counter()
            return
        if robot not in self.pending or stamp_ns(msg.header.stamp) != self.sim_ns:
            return
        self.latencies.append(time.perf_counter() - self.published_at)
        self.wheels[robot, 0] = msg.left
        self.wheels[robot, 1] = msg.right
        self.pending.discard(robot)
        if not self.pending:
            self.cmd_phases.append(time.perf_counter() - self.published_at)
            self._step()

    def _step(self) -> None:
        self.wheels[self.failed] = 0.0
        self.physics.step(self.wheels)
        after = self.physics.poses()
        self.cycle += 1
        self.cycles_run += 1
        self.sim_ns += self.dt_ns
        now = time.perf_counter()
        if now - self.clock_sent >= self.clock_period:
            self._publish_clock()
        if self.poses_pub.get_subscription_count():  # ground truth for recorders and viewers only
            self._fill_pose_array(after)
            self.poses_pub.publish(self.pose_array)
        tick = SimCycle()
        tick.header.stamp = to_stamp(self.sim_ns)
        tick.header.frame_id = "world"
        tick.cycle = self.cycle
        tick.x = array.array("d", np.ascontiguousarray(after[:, 0]).tobytes())
        tick.y = array.array("d", np.ascontiguousarray(after[:, 1]).tobytes())
        tick.heading = array.array("d", np.ascontiguousarray(after[:, 2]).tobytes())
        tick.stopped = array.array("I", self.stopped)
        self.stopped = []
        self.waiting_go = True
        self.go_wait_since = time.perf_counter()
        self.last_tick = tick
        self.cycle_pub.publish(tick)

    def _on_timer(self) -> None:
        if not self.running:
            return
        now = time.perf_counter()
        timeout = float(self.get_parameter("watchdog_timeout").value)
        resend = float(self.get_parameter("resend_after").value)
        if self.waiting_go and now - self.go_wait_since > resend:
            self.go_wait_since = now  # the tick or its answer was lost (e.g. not yet matched): tick again
            self.cycle_pub.publish(self.last_tick)
            return
        if self.mode == "realtime":
            if self.waiting_go:
                return  # the trial manager has not started the trial yet
            self.wheels[(now - self.last_cmd) > timeout] = 0.0
            self._step()
            self.waiting_go = False  # real time does not wait: failures apply when /sim/go arrives
            self._sense_and_publish()
            return
        if not self.pending:
            return
        late = now - self.published_at
        if late > timeout:
            stamp = to_stamp(self.sim_ns)
            for robot in sorted(self.pending):
                self.get_logger().warning(f"watchdog: robot {robot} sent no command for {late:.2f} s: stopped")
                self.failed[robot] = True
                self.physics.set_failed(robot)
                self.stopped.append(robot)
                self.watchdog_stops += 1
                event = FailureEvent(robot_id=robot, cause="watchdog")
                event.header.stamp = stamp
                self.failure_pub.publish(event)
            self.pending.clear()
            self._step()
        elif late > resend and not self.resent:
            self._sense_and_publish(only=set(self.pending))

    def _publish_stats(self) -> None:
        """The finished trial's figures on ~/stats (JSON): cycles, command latencies (ms)."""
        latency = np.asarray(self.latencies) * 1e3
        stats = {"cycles": self.cycle, "commands": int(latency.size),
                 "cmd_latency_ms_p50": float(np.percentile(latency, 50)) if latency.size else None,
                 "cmd_latency_ms_p99": float(np.percentile(latency, 99)) if latency.size else None,
                 "watchdog_stops": int(self.watchdog_stops),
                 "go_wait_ms_mean": 1e3 * float(np.mean(self.go_waits)) if self.go_waits else None,
                 "cmd_phase_ms_mean": 1e3 * float(np.mean(self.cmd_phases)) if self.cmd_phases else None}
        self.go_waits = []
        self.cmd_phases = []
        self.latencies = []
        self.watchdog_stops = 0
        self.stats_pub.publish(String(data=json.dumps(stats)))

    def _publish_clock(self) -> None:
        self.clock_sent = time.perf_counter()
        self.clock_pub.publish(ClockMsg(clock=to_stamp(self.sim_ns)))

    def _fill_pose_array(self, poses: np.ndarray) -> None:
        self.pose_array.header.stamp = to_stamp(self.sim_ns)
        for pose, (x, y, heading) in zip(self.pose_array.poses, poses.tolist()):
            pose.position.x = x
            pose.position.y = y
            pose.orientation.z = math.sin(0.5 * heading)
            pose.orientation.w = math.cos(0.5 * heading)


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    try:
        node = SimNode(parameter_overrides=[])
    except (WorldError, ValueError, OSError) as error:
        print(f"swarm_sim: error: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    return spin_nodes([node])


if __name__ == "__main__":
    sys.exit(main())
