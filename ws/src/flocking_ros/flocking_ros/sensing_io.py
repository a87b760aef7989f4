"""The overhead tracker's emulated sensing as ROS messages, for the simulator and the tracker to come.

Per robot ``k`` it publishes (sensor QoS: best effort, keep last 1; range_bearing also offers a deadline)
``/robot_<k>/range_bearing`` (RangeBearingArray), ``/robot_<k>/goal_bearing`` (GoalBearing),
``/robot_<k>/ir`` (IrReadings) and ``/robot_<k>/odom`` (Odometry2D). Range/bearing, goal bearing
and IR are in the robot frame ``robot_<k>/base_link`` (m, rad, x forward, y left); odometry is the
robot's pose in the ``odom`` frame, which here is the world frame (m, m, rad). The readings come
from ``flocking_core.world.sensing.emulate_range_bearing``.
"""
from __future__ import annotations

import array
import math
import time
from typing import Any, Collection

import numpy as np
from rclpy.node import Node

from flocking_core.world.sensing import SENSOR_RANGE, emulate_range_bearing
from flocking_interfaces.msg import GoalBearing, IrReadings, Odometry2D, RangeBearingArray
from flocking_ros.adapter import QUIET_PUB, SENSING_DEADLINE, SENSOR, sensor_qos, to_stamp


class SensingPublisher:
    """The sensor topics of ``robots`` robots on ``node``.

    ``robot_model`` gives the IR layout (``ir_angle_array()`` rad, ``ir_min_range`` and
    ``ir_max_range`` m); ``sensor_range`` (m) is the range/bearing sensor's reach; the publishers
    offer ``deadline`` (s, None or 0 = none): a subscriber requesting a deadline of at least this
    (an LD node requests its ``max_sensing_age``) is matched.
    """

    def __init__(self, node: Node, robots: int, robot_model: Any, sensor_range: float = SENSOR_RANGE,
                 deadline: float | None = SENSING_DEADLINE) -> None:
        self.robots = robots
        rb_qos = sensor_qos(deadline)  # the deadline on range_bearing only: it paces a robot's cycle
        self.sensor_range = sensor_range  # m: the emulated range/bearing sensor's reach
        ir_angles = array.array("d", robot_model.ir_angle_array().tobytes())
        self.rb_pubs, self.goal_pubs, self.ir_pubs, self.odom_pubs = [], [], [], []
        self.rb_msgs, self.goal_msgs, self.ir_msgs, self.odom_msgs = [], [], [], []
        for k in range(robots):
            ns = f"/robot_{k}"
            frame = f"robot_{k}/base_link"
            self.rb_pubs.append(node.create_publisher(RangeBearingArray, f"{ns}/range_bearing", rb_qos,
                                                      event_callbacks=QUIET_PUB))
            self.goal_pubs.append(node.create_publisher(GoalBearing, f"{ns}/goal_bearing", SENSOR,
                                                        event_callbacks=QUIET_PUB))
            self.ir_pubs.append(node.create_publisher(IrReadings, f"{ns}/ir", SENSOR, event_callbacks=QUIET_PUB))
            self.odom_pubs.append(node.create_publisher(Odometry2D, f"{ns}/odom", SENSOR, event_callbacks=QUIET_PUB))
            rb = RangeBearingArray()
            rb.header.frame_id = frame
            goal = GoalBearing()
            goal.header.frame_id = frame
            goal.has_vector = True
            ir = IrReadings()
            ir.header.frame_id = frame
            ir.angle = ir_angles
            ir.min_range = float(robot_model.ir_min_range)
            ir.max_range = float(robot_model.ir_max_range)
            odom = Odometry2D()
            odom.header.frame_id = "odom"
            self.rb_msgs.append(rb)
            self.goal_msgs.append(goal)
            self.ir_msgs.append(ir)
            self.odom_msgs.append(odom)

    def publish(self, poses: np.ndarray, ir: np.ndarray, goal: tuple[float, float], stamp: int, cycle: int,
                range_noise: float = 0.0, bearing_noise: float = 0.0, seed: int = 0,
                only: Collection[int] | None = None, trial: int = 0) -> float:
        """Publish one sensory cycle of ``trial``, stamped ``stamp`` (ns), for every robot or ``only`` these.

        ``poses`` (n, 3) = (x m, y m, heading rad) in the world frame, ``ir`` (n, n_ir) readings in m
        from the rim, ``goal`` the goal centre (m, world frame); the noise (std: m, rad) is drawn
        from ``seed`` and ``cycle``. Returns ``time.perf_counter()`` just before the first message
        went out.
        """
        readings = emulate_range_bearing(poses, self.sensor_range, goal, range_noise, bearing_noise, seed, cycle)
        time_stamp = to_stamp(stamp)
        xs, ys, headings = poses[:, 0].tolist(), poses[:, 1].tolist(), poses[:, 2].tolist()
        started = time.perf_counter()
        for i, (_, ranges, bear_x, bear_y, gx, gy) in enumerate(readings):
            if only is not None and i not in only:
                continue
            rb = self.rb_msgs[i]
            rb.header.stamp = time_stamp
            rb.cycle = cycle
            rb.range = array.array("d", ranges.tobytes())
            rb.bearing = array.array("d", np.arctan2(bear_y, bear_x).tobytes())
            rb.bearing_x = array.array("d", bear_x.tobytes())
            rb.bearing_y = array.array("d", bear_y.tobytes())
            goal_msg = self.goal_msgs[i]
            goal_msg.header.stamp = time_stamp
            goal_msg.bearing = math.atan2(gy, gx)
            goal_msg.x = gx
            goal_msg.y = gy
            ir_msg = self.ir_msgs[i]
            ir_msg.header.stamp = time_stamp
            ir_msg.range = array.array("d", ir[i].tobytes())
            odom = self.odom_msgs[i]
            odom.header.stamp = time_stamp
            odom.x = xs[i]
            odom.y = ys[i]
            odom.heading = headings[i]
            rb.trial = goal_msg.trial = ir_msg.trial = odom.trial = trial
            self.odom_pubs[i].publish(odom)
            self.ir_pubs[i].publish(ir_msg)
            self.goal_pubs[i].publish(goal_msg)
            self.rb_pubs[i].publish(rb)
        return started
