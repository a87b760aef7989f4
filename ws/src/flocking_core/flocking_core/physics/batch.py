"""The ``batch`` backend: the batch engine's own kinematics, contacts and IR casts, one trial."""
from __future__ import annotations

import numpy as np

from flocking_core.world.geometry import build_proximity_grid, segments_to_boxes
from flocking_core.world.kinematics import drive_step
from flocking_core.world.layout import RobotModel, World
from flocking_core.world.sensing import IrCaster


class BatchBackend:
    """Kinematic discs with the core's contact resolution: identical to one trial of the engine."""

    name = "batch"

    def __init__(self, world: World, robot: RobotModel, dt: float) -> None:
        self.world = world
        self.robot = robot
        self.dt = dt
        self.n = world.robots
        self._boxes = segments_to_boxes(world.segments)
        self._contact_grid = build_proximity_grid(world.arena_side, world.cylinders, self._boxes, robot.radius)
        self._ir = IrCaster(world, robot)
        self._px = np.zeros(self.n)
        self._py = np.zeros(self.n)
        self._heading = np.zeros(self.n)
        self._movable = np.ones(self.n, dtype=np.bool_)

    def reset(self, poses: np.ndarray) -> None:
        """Place the robots at poses (n, 3) and clear every failure."""
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape != (self.n, 3):
            raise ValueError(f"poses must have shape ({self.n}, 3), got {poses.shape}")
        self._px[:] = poses[:, 0]
        self._py[:] = poses[:, 1]
        self._heading[:] = poses[:, 2]
        self._movable[:] = True

    def set_failed(self, robot: int, failed: bool = True) -> None:
        """Freeze (or release) one robot."""
        self._movable[robot] = not failed

    def step(self, wheels: np.ndarray) -> None:
        """Advance one sensory cycle with wheel speeds (n, 2) in m/s."""
        wheels = np.asarray(wheels, dtype=np.float64)
        if wheels.shape != (self.n, 2):
            raise ValueError(f"wheels must have shape ({self.n}, 2), got {wheels.shape}")
        drive_step(self._px, self._py, self._heading, wheels[:, 0].copy(), wheels[:, 1].copy(), self._movable,
                   self.robot.wheel_base, self.robot.radius, self.world.arena_side, self.world.cylinders,
                   self._boxes, self._contact_grid, self.dt)

    def poses(self) -> np.ndarray:
        """Return the poses (n, 3) = (x, y, heading)."""
        return np.stack([self._px, self._py, self._heading], axis=1)

    def ir_readings(self) -> np.ndarray:
        """Return the IR readings (n, sensors), m from each robot's rim."""
        return self._ir.readings(self._px, self._py, self._heading)
