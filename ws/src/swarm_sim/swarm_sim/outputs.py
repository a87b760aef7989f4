"""What the simulator node publishes about the world after a cycle: poses and the lockstep tick.

``/sim/poses`` (PoseArray, world frame) is the ground truth, for recorders, viewers, the synthetic
camera (which renders every message in lockstep) and the trial manager's true cost. With sensing
``sim`` the same poses also go out on ``/robot_poses``, the poses the trial manager scores from
(``flocking_ros.adapter.ROBOT_POSES``); with sensing ``tracker`` the tracker publishes those.
``/sim/cycle`` (SimCycle) carries each cycle's true poses, the robots the watchdog stopped, the
wheels applied and the per-robot counts of clamped and rejected commands.
"""
from __future__ import annotations

import array

import numpy as np
from geometry_msgs.msg import PoseArray
from rclpy.node import Node

from flocking_interfaces.msg import SimCycle
from flocking_ros.adapter import QUIET_PUB, RELIABLE, ROBOT_POSES, fill_pose_array, to_stamp


def _doubles(values: np.ndarray) -> array.array:
    return array.array("d", np.ascontiguousarray(values, dtype=np.float64).tobytes())


class WorldOutputs:
    """The pose and tick publishers of the simulator node ``node``; ``scoring`` adds ``/robot_poses``."""

    def __init__(self, node: Node, scoring: bool) -> None:
        self.poses_pub = node.create_publisher(PoseArray, "/sim/poses", RELIABLE, event_callbacks=QUIET_PUB)
        self.robot_poses_pub = node.create_publisher(PoseArray, ROBOT_POSES, RELIABLE,
                                                     event_callbacks=QUIET_PUB) if scoring else None
        self.cycle_pub = node.create_publisher(SimCycle, "/sim/cycle", RELIABLE, event_callbacks=QUIET_PUB)
        self.pose_array = PoseArray()
        self.pose_array.header.frame_id = "world"
        self.always_truth = not scoring  # the camera renders /sim/poses: publish them even before it matches

    def poses(self, poses: np.ndarray, ns: int) -> PoseArray:
        """Publish ``poses`` (n, 3) stamped ``ns`` on ``/robot_poses`` and ``/sim/poses`` (if anyone listens)."""
        fill_pose_array(self.pose_array, poses, ns)
        if self.robot_poses_pub is not None:  # first: they end the trial manager's cycle (and it answers with a go)
            self.robot_poses_pub.publish(self.pose_array)
        if self.always_truth or self.poses_pub.get_subscription_count():
            self.poses_pub.publish(self.pose_array)
        return self.pose_array

    def tick(self, cycle: int, ns: int, after: np.ndarray, applied: np.ndarray, stopped: list[int],
             clamped: np.ndarray, rejected: np.ndarray, trial: int = 0) -> SimCycle:
        """Publish and return the SimCycle of ``cycle`` of ``trial`` (stamp ``ns``): poses after the step, wheels."""
        tick = SimCycle(trial=trial)
        tick.header.stamp = to_stamp(ns)
        tick.header.frame_id = "world"
        tick.cycle = cycle
        tick.x, tick.y, tick.heading = _doubles(after[:, 0]), _doubles(after[:, 1]), _doubles(after[:, 2])
        tick.stopped = array.array("I", stopped)
        tick.left, tick.right = _doubles(applied[:, 0]), _doubles(applied[:, 1])
        tick.clamped_commands = array.array("I", clamped.tobytes())
        tick.rejected_commands = array.array("I", rejected.tobytes())
        self.cycle_pub.publish(tick)
        return tick

    def resend(self, tick: SimCycle) -> None:
        """Publish the last tick and poses again (the trial manager's answer to them was lost)."""
        self.cycle_pub.publish(tick)
        if self.robot_poses_pub is not None:
            self.robot_poses_pub.publish(self.pose_array)
        else:
            self.poses_pub.publish(self.pose_array)
