"""The tracker node without a usable calibration: it runs, refuses every frame and says why."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, ContextManager

import numpy as np

from flocking_core.ld.robot import load_robot
from flocking_core.world.geometry import start_poses
from flocking_core.world.layout import with_robot_count

ROBOTS = 5


def test_missing_calibration_refuses_every_frame(ros_env_factory: Callable[[int], ContextManager[None]],
                                                 tmp_path: Path) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from overhead_tracker.tracker_node import TrackerNode

    with ros_env_factory(96):
        ctx = Context()
        rclpy.init(context=ctx)
        try:
            node = TrackerNode(context=ctx, parameter_overrides=[
                Parameter("robots", value=ROBOTS), Parameter("calibration", value=str(tmp_path / "missing.yaml"))])
            node.pipeline.reset(start_poses(with_robot_count("obs1", ROBOTS), load_robot("moorebot"), 1), 0.0)
            result = node.track(np.zeros((1080, 1920, 3), dtype=np.uint8), 1_000_000_000)
            assert result is not None and "no calibration" in result.error and not result.sensed.any()
            level, message, _ = node.stats.status(time.monotonic())
            assert level == 2 and "no calibration" in message
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)
