"""Differential-drive kinematics and contact handling for one trial (numba, world frame, SI units)."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flocking_core.ld.law import wrap_angle

from .geometry import resolve_contacts

CONTACT_ITERATIONS = 4


@njit(cache=True, error_model="numpy")
def drive_step(px: np.ndarray, py: np.ndarray, heading: np.ndarray, left: np.ndarray, right: np.ndarray,
               movable: np.ndarray, wheel_base: float, radius: float, side: float,
               cylinders: np.ndarray, boxes: np.ndarray, contact_grid: np.ndarray, dt: float) -> None:
    """Advance every movable robot one cycle of ``dt`` s at wheel speeds (m/s), then resolve contacts.

    Midpoint integration: the robot moves v*dt along the heading at the middle of the cycle.
    """
    n = px.shape[0]
    for i in range(n):
        if not movable[i]:
            continue
        v = 0.5 * (left[i] + right[i])
        w = (right[i] - left[i]) / wheel_base
        mid = heading[i] + 0.5 * w * dt
        px[i] += v * dt * math.cos(mid)
        py[i] += v * dt * math.sin(mid)
        heading[i] = wrap_angle(heading[i] + w * dt)
    resolve_contacts(px, py, movable, radius, side, cylinders, boxes, contact_grid, CONTACT_ITERATIONS)
