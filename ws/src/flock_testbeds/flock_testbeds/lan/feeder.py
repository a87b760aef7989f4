"""Feed LD nodes fixed sensing in real time and report their status, as JSON lines (for tests of robot bases).

    ip netns exec <ws> python -m flock_testbeds.lan.feeder --robots 0,1 --rate 5 [--goal 1.0]

Publishes each robot's four inputs (range_bearing, goal_bearing, ir, odom) every 1/rate s, stamped with
the wall clock, trial 0 (no trial manager): two neighbours at 1.0 m and 1.5 m, bearings ``--side`` x
(0.5, 0.8) rad and the goal at ``--side`` x ``--goal`` rad (``--side`` 1: left, the LD law turns
counter-clockwise; -1: the mirror image), IR clear. Requests on stdin, one JSON object a line:
  {"op": "sense", "robot": 0, "on": false}   -> {"event": "sense", "robot": 0, "on": false, "last": t}
        (``last``: monotonic time of that robot's last sensing published; sensing starts on)
  {"op": "fail", "robot": 0}                  -> {"event": "fail", "robot": 0, "sent": t}
  {"op": "quit"}
and events on stdout: {"event": "ready"} once every LD node subscribes all four inputs and reported a
status, then {"event": "status", "robot", "state", "base_state", "commands_sent"} on each change of
state or base_state. ``t`` is time.monotonic(), the same clock in every namespace.
"""
from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy

from flocking_interfaces.msg import FailureEvent, GoalBearing, IrReadings, Odometry2D, RangeBearingArray, RobotStatus
from flocking_ros.adapter import RELIABLE, STATUS, to_stamp

TOPICS = (("range_bearing", RangeBearingArray), ("goal_bearing", GoalBearing), ("ir", IrReadings),
          ("odom", Odometry2D))


def emit(event: str, **fields: Any) -> None:
    """Print one event line (with the monotonic time)."""
    print(json.dumps(dict(event=event, t=time.monotonic(), **fields)), flush=True)


class Feeder:
    """The sensing publishers and status subscriptions of ``robots``."""

    def __init__(self, robots: list[int], side: float, goal: float) -> None:
        self.node = rclpy.create_node("sensing_feeder")
        offered = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, deadline=Duration(seconds=0.1))
        self.robots, self.side, self.goal = robots, side, goal
        self.pubs = {(k, name): self.node.create_publisher(kind, f"/robot_{k}/{name}", offered)
                     for k in robots for name, kind in TOPICS}
        self.failures = self.node.create_publisher(FailureEvent, "/trial/failures", RELIABLE)
        self.on = {k: True for k in robots}
        self.last = {k: 0.0 for k in robots}
        self.cycle = 0
        self.status: dict[int, tuple[str, str]] = {}
        self.ready = False
        self.lock = threading.Lock()
        for k in robots:
            self.node.create_subscription(RobotStatus, f"/robot_{k}/status", self._on_status, STATUS)

    def _on_status(self, msg: RobotStatus) -> None:
        key = (msg.state, msg.base_state)
        if self.status.get(msg.robot_id) != key:
            self.status[msg.robot_id] = key
            emit("status", robot=int(msg.robot_id), state=msg.state, base_state=msg.base_state,
                 commands_sent=int(msg.commands_sent))

    def publish(self) -> None:
        """Publish one cycle of sensing for every robot whose sensing is on."""
        stamp = to_stamp(time.time_ns())
        bearings = [self.side * 0.5, self.side * 0.8]
        for k in self.robots:
            with self.lock:
                if not self.on[k]:
                    continue
            msgs = {"range_bearing": RangeBearingArray(range=[1.0, 1.5], bearing=bearings, cycle=self.cycle),
                    "goal_bearing": GoalBearing(bearing=self.side * self.goal),
                    "ir": IrReadings(range=[0.8] * 4, angle=[1.0, 0.3, -0.3, -1.0], min_range=0.1, max_range=0.8),
                    "odom": Odometry2D(x=0.0, y=0.0, heading=0.0)}
            for name, msg in msgs.items():
                msg.header.stamp = stamp
                self.pubs[(k, name)].publish(msg)
            self.last[k] = time.monotonic()
        self.cycle += 1
        if not self.ready and all(p.get_subscription_count() > 0 for p in self.pubs.values()) \
                and len(self.status) == len(self.robots):
            self.ready = True
            emit("ready")

    def handle(self, request: dict[str, Any]) -> bool:
        """Carry one request out; False on quit."""
        op, k = request.get("op"), int(request.get("robot", -1))
        if op == "sense":
            with self.lock:
                self.on[k] = bool(request["on"])
                last = self.last[k]
            emit("sense", robot=k, on=self.on[k], last=last)
        elif op == "fail":
            event = FailureEvent(robot_id=k, cause="injected", trial=0)
            event.header.stamp = to_stamp(time.time_ns())
            self.failures.publish(event)
            emit("fail", robot=k, sent=time.monotonic())
        elif op == "quit":
            return False
        else:
            emit("error", message=f"unknown op {op!r}")
        return True


def main(argv: list[str] | None = None) -> int:
    """Feed sensing until "quit" or the end of stdin."""
    parser = argparse.ArgumentParser(prog="python -m flock_testbeds.lan.feeder", description=__doc__.splitlines()[0])
    parser.add_argument("--robots", required=True, help="robot ids, comma-separated")
    parser.add_argument("--rate", type=float, default=5.0, help="sensing cycles per second")
    parser.add_argument("--side", type=float, default=1.0, choices=(1.0, -1.0), help="1: turn left, -1: right")
    parser.add_argument("--goal", type=float, default=1.0, help="goal bearing (rad) on that side")
    args = parser.parse_args(argv)
    rclpy.init()
    feeder = Feeder([int(k) for k in args.robots.split(",")], args.side, args.goal)
    feeder.node.create_timer(1.0 / args.rate, feeder.publish)
    requests: list[dict[str, Any]] = []
    done = threading.Event()

    def read() -> None:
        for line in sys.stdin:
            if line.strip():
                requests.append(json.loads(line))
        done.set()

    threading.Thread(target=read, daemon=True).start()
    try:
        while not done.is_set() or requests:
            rclpy.spin_once(feeder.node, timeout_sec=0.01)
            while requests:
                if not feeder.handle(requests.pop(0)):
                    return 0
    finally:
        feeder.node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
