"""The interface every physics backend implements (world frame, SI units, REP-103)."""
from __future__ import annotations

from typing import Protocol

import numpy as np


class PhysicsBackend(Protocol):
    """A physics backend: one world's robots, stepped one sensory cycle at a time."""

    name: str

    def reset(self, poses: np.ndarray) -> None:
        """Place the robots at poses (n, 3) = (x, y, heading) and clear every failure."""

    def set_failed(self, robot: int, failed: bool = True) -> None:
        """Freeze (or release) one robot: a failed robot does not move and is still an obstacle."""

    def step(self, wheels: np.ndarray) -> None:
        """Advance one sensory cycle with wheel speeds (n, 2) = (left, right) in m/s."""

    def poses(self) -> np.ndarray:
        """Ground-truth poses (n, 3) = (x, y, heading)."""

    def ir_readings(self) -> np.ndarray:
        """IR readings (n, sensors), m from each robot's rim, max_range where nothing is seen."""
