"""The LD control law (paper eqs. 2-7, SPEC section 2) and its collision avoidance, in numba.

Robot frame (REP-103): x forward, y left, angles counter-clockwise positive. Neighbour and goal
bearings enter as unit vectors, u(phi) = (cos phi, sin phi), nearest neighbour first.

Collision avoidance (the paper gives no law; this is ours): if any IR reading is below the trigger
distance the robot turns away from the side (sensors at positive or negative mounting angles)
whose nearest reading is smaller. If a front sensor (within FRONT_SECTOR of straight ahead) is
triggered it spins in place at +-avoid_speed; if only side sensors are, it veers away while driving
on (wheels at 1.5 and 0.5 times avoid_speed), which lets robots slide along walls and obstacles
instead of stalling in front of them. With ``hold_spin`` (robot model ``avoid_hold_spin``) a spin
keeps the direction it started with until the front is clear: a robot squarely facing a wall sees
both front sensors at nearly equal distances, and without the hold its chosen side can flip every
cycle, so it dithers in place (docs/FIDELITY.md). Avoidance pre-empts flock centring but CoM is
still computed, so CoM_prev stays current.

Controllers: CONTROLLER_LD (the paper's law), CONTROLLER_CENTRING (LD without the dCoM alignment
term: turn = K0*K1*angle(CoM)) and CONTROLLER_BOIDS (Reynolds-style alignment with explicit
neighbour headings: the dCoM direction is replaced by the direction of the summed neighbour
heading vectors).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

CONTROLLER_LD = 0
CONTROLLER_CENTRING = 1
CONTROLLER_BOIDS = 2
CONTROLLERS = {"ld": CONTROLLER_LD, "centring": CONTROLLER_CENTRING, "boids": CONTROLLER_BOIDS}
RANGE_BEARING_CONTROLLERS = ("ld", "centring")  # work from range and bearing alone; boids needs neighbour headings

FRONT_SECTOR = math.radians(30.0)  # rad: IR sensors this close to straight ahead count as front

# Parameter vector layout (flocking_core.ld.params.PARAM_NAMES order).
I_V, I_N, I_C, I_M, I_K0, I_K1, I_K2, I_P = range(8)


@njit(cache=True, error_model="numpy", inline="always")
def vector_angle(x: float, y: float) -> float:
    """Direction (rad, (-pi, pi]) of a vector; 0 for the zero vector."""
    if x == 0.0 and y == 0.0:
        return 0.0
    return math.atan2(y, x)


@njit(cache=True, error_model="numpy", inline="always")
def wrap_angle(angle: float) -> float:
    """Wrap an angle (rad) to (-pi, pi]."""
    wrapped = angle - 2.0 * math.pi * math.floor((angle + math.pi) / (2.0 * math.pi))
    return math.pi if wrapped <= -math.pi else wrapped


@njit(cache=True, error_model="numpy", inline="always")
def odometry_delta(x0: float, y0: float, h0: float, x1: float, y1: float, h1: float) -> tuple[float, float, float]:
    """Odometry between two poses (world frame): (dh, ex, ey).

    dh is the heading change (rad, wrapped); e the displacement expressed in the robot frame rotated
    by dh/2 from the first pose (midpoint approximation).
    """
    dh = wrap_angle(h1 - h0)
    mid = h0 + 0.5 * dh
    c = math.cos(mid)
    s = math.sin(mid)
    wx = x1 - x0
    wy = y1 - y0
    return dh, c * wx + s * wy, -s * wx + c * wy


@njit(cache=True, error_model="numpy", inline="always")
def previous_com(prev_x: float, prev_y: float, dh: float, ex: float, ey: float) -> tuple[float, float]:
    """Move the previous cycle's CoM into the current robot frame: CoM' (m), eq. 3.

    CoM' = R(-dh/2) * (R(-dh/2) * CoM_prev - e), with dh the heading change (rad) and e the
    displacement in the frame rotated by dh/2 (m), from ``odometry_delta``.
    """
    c = math.cos(0.5 * dh)
    s = math.sin(0.5 * dh)
    ax = c * prev_x + s * prev_y - ex
    ay = -s * prev_x + c * prev_y - ey
    return c * ax + s * ay, -s * ax + c * ay


@njit(cache=True, error_model="numpy", inline="always")
def ld_step(params: np.ndarray, count: int, ranges: np.ndarray, bear_x: np.ndarray, bear_y: np.ndarray,
            head_x: np.ndarray, head_y: np.ndarray, goal_x: float, goal_y: float,
            has_prev: bool, prev_x: float, prev_y: float, dh: float, ex: float, ey: float,
            ir: np.ndarray, ir_left: np.ndarray, ir_front: np.ndarray, ir_trigger: float, avoid_speed: float,
            max_wheel_speed: float, controller: int, spin_prev: float = 0.0,
            hold_spin: bool = False) -> tuple[float, float, float, float, float]:
    """One sensory cycle of one robot: (left, right, com_x, com_y, spin).

    Returns the wheel speeds (m/s), CoM (robot frame, m) and the spin direction of this cycle (+1
    counter-clockwise, -1 clockwise, 0 not spinning), which is ``spin_prev`` of the next cycle.

    ``count`` neighbours are given nearest first; only the first N with range <= M are used.
    ``head_x/head_y`` (neighbour headings as unit vectors in the robot frame) are read by the boids
    controller only. ``ir_left[k]`` is True for sensors mounted on the left (positive angle).
    """
    n_max = params[I_N]
    cushion = params[I_C]
    max_range = params[I_M]
    com_x = params[I_P] * goal_x
    com_y = params[I_P] * goal_y
    hsum_x = 0.0
    hsum_y = 0.0
    used = 0
    limit = int(n_max)
    for k in range(count):
        r = ranges[k]
        if r > max_range or used >= limit:  # no early exit: this loop shape compiles ~2x faster
            continue
        weight = (r - cushion) / n_max
        com_x += weight * bear_x[k]
        com_y += weight * bear_y[k]
        if controller == CONTROLLER_BOIDS:
            hsum_x += head_x[k]
            hsum_y += head_y[k]
        used += 1

    if controller == CONTROLLER_BOIDS:
        align_angle = vector_angle(hsum_x, hsum_y)
    elif controller == CONTROLLER_CENTRING:
        align_angle = 0.0
    else:
        if has_prev:
            moved_x, moved_y = previous_com(prev_x, prev_y, dh, ex, ey)
        else:
            moved_x = com_x
            moved_y = com_y
        align_angle = vector_angle(com_x - moved_x, com_y - moved_y)  # angle(dCoM), eq. 4

    turn = params[I_K0] * (align_angle + params[I_K1] * vector_angle(com_x, com_y))
    # |CoM| cos(angle(CoM)) is the forward component of CoM (eq. 5).
    gain = (max_range + params[I_K2] * com_x) / max_range
    left, right, spin = avoid_collisions((params[I_V] - turn) * gain, (params[I_V] + turn) * gain, ir, ir_left,
                                         ir_front, ir_trigger, avoid_speed, spin_prev, hold_spin)
    left = min(max(left, -max_wheel_speed), max_wheel_speed)
    right = min(max(right, -max_wheel_speed), max_wheel_speed)
    return left, right, com_x, com_y, spin


@njit(cache=True, error_model="numpy", inline="always")
def avoid_collisions(left: float, right: float, ir: np.ndarray, ir_left: np.ndarray, ir_front: np.ndarray,
                     ir_trigger: float, avoid_speed: float, spin_prev: float,
                     hold_spin: bool) -> tuple[float, float, float]:
    """Apply the collision avoidance (module docstring) to the flocking wheel speeds (left, right) m/s.

    Returns the wheel speeds (m/s) and this cycle's spin direction (+1, -1, or 0 not spinning).
    """
    nearest_left = ir_trigger
    nearest_right = ir_trigger
    front_blocked = False
    for k in range(ir.shape[0]):
        if ir_left[k]:
            nearest_left = min(nearest_left, ir[k])
        else:
            nearest_right = min(nearest_right, ir[k])
        if ir_front[k] and ir[k] < ir_trigger:
            front_blocked = True
    spin = 0.0
    if nearest_left < ir_trigger or nearest_right < ir_trigger:
        away = -1.0 if nearest_left <= nearest_right else 1.0  # -1: turn right (clockwise)
        if front_blocked:
            if hold_spin and spin_prev != 0.0:
                away = spin_prev
            spin = away
            left, right = -away * avoid_speed, away * avoid_speed
        else:
            left, right = avoid_speed * (1.0 - 0.5 * away), avoid_speed * (1.0 + 0.5 * away)
    return left, right, spin
