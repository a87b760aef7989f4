"""The LD equations (paper eqs. 2-7) against hand-computed cases, and the collision avoidance."""
import math

import numpy as np
import pytest

from flocking_core.ld.law import CONTROLLER_CENTRING, CONTROLLER_LD, FRONT_SECTOR, ld_step, odometry_delta, vector_angle
from flocking_core.ld.params import LDParams

MAX_WHEEL = 0.30
TRIGGER = 0.25
AVOID = 0.15
IR_ANGLES = np.radians([60.0, 20.0, -20.0, -60.0])
IR_LEFT = IR_ANGLES > 0
IR_FRONT = np.abs(IR_ANGLES) < FRONT_SECTOR
CLEAR = np.full(4, 0.8)


def step(params, ranges=(), bearings=(), goal=0.0, prev=None, dh=0.0, e=(0.0, 0.0), ir=CLEAR, controller=CONTROLLER_LD):
    """(left, right, com_x, com_y) of one cycle."""
    return step_with_spin(params, ranges, bearings, goal, prev, dh, e, ir, controller)[:4]


def step_with_spin(params, ranges=(), bearings=(), goal=0.0, prev=None, dh=0.0, e=(0.0, 0.0), ir=CLEAR,
                   controller=CONTROLLER_LD, spin_prev=0.0, hold_spin=False):
    ranges = np.array(ranges, dtype=float).reshape(-1)
    bearings = np.array(bearings, dtype=float).reshape(-1)
    size = max(len(ranges), 1)
    pad = lambda a: np.concatenate([a, np.zeros(size - len(a))])  # noqa: E731
    has_prev = prev is not None
    prev = prev or (0.0, 0.0)
    return ld_step(params.as_array(), len(ranges), pad(ranges), pad(np.cos(bearings)), pad(np.sin(bearings)),
                   np.zeros(size), np.zeros(size), math.cos(goal), math.sin(goal), has_prev, prev[0], prev[1],
                   dh, e[0], e[1], np.asarray(ir, dtype=float), IR_LEFT, IR_FRONT, TRIGGER, AVOID, MAX_WHEEL,
                   controller, spin_prev, hold_spin)


def test_neighbour_straight_ahead_at_the_cushion_adds_nothing():
    p = LDParams(V=0.2, N=4, C=0.7, M=2.0, K0=0.05, K1=1.0, K2=0.5, P=1.0)
    left, right, cx, cy = step(p, ranges=[0.7], bearings=[0.0], goal=0.0)
    assert (cx, cy) == pytest.approx((1.0, 0.0))  # (r - C)/N = 0: only the goal term P*u(0)
    gain = (2.0 + 0.5 * 1.0) / 2.0  # eq. 5 with |CoM| cos(angle(CoM)) = 1
    assert left == pytest.approx(0.2 * gain) and right == pytest.approx(0.2 * gain)


def test_neighbour_ahead_beyond_the_cushion_pulls_forward():
    p = LDParams(V=0.1, N=2, C=0.5, M=2.0, K0=0.05, K1=1.0, K2=1.0, P=1.0)
    _, _, cx, cy = step(p, ranges=[1.5], bearings=[0.0], goal=math.pi / 2)
    assert (cx, cy) == pytest.approx(((1.5 - 0.5) / 2, 1.0))  # eq. 2: ((r-C)/N) u(0) + P u(pi/2)


def test_pure_rotation_moves_the_previous_com_into_the_new_frame():
    # The robot turned by dh without moving: CoM' = R(-dh) CoM_prev, so a fixed world point gives dCoM = 0.
    p = LDParams(V=0.2, N=4, C=0.7, M=2.0, K0=0.1, K1=0.0, K2=0.0, P=1.0)
    dh = 0.3
    goal_now = -dh  # the goal, straight ahead before the turn, now lies at -dh
    prev = (1.0, 0.0)
    left, right, cx, cy = step(p, goal=goal_now, prev=prev, dh=dh)
    assert (cx, cy) == pytest.approx((math.cos(-dh), math.sin(-dh)))
    # dCoM = 0 -> angle 0; K1 = 0 -> no turn at all.
    assert left == pytest.approx(right) == pytest.approx(0.2)


def test_com_moving_left_turns_left():
    p = LDParams(V=0.1, N=4, C=0.7, M=2.0, K0=0.05, K1=0.0, K2=0.0, P=1.0)
    left, right, _, _ = step(p, goal=0.2, prev=(1.0, 0.0))  # CoM moved from angle 0 to 0.2: dCoM points left
    d_com = (math.cos(0.2) - 1.0, math.sin(0.2))
    turn = 0.05 * math.atan2(d_com[1], d_com[0])
    assert (left, right) == pytest.approx((0.1 - turn, 0.1 + turn))
    assert right > left


def test_n_zero_ignores_neighbours():
    p = LDParams(V=0.2, N=0, C=0.7, M=2.0, K0=0.05, K1=1.0, K2=0.5, P=2.0)
    with_neighbours = step(p, ranges=[0.3, 1.0], bearings=[0.5, -1.0], goal=0.4)
    alone = step(p, goal=0.4)
    assert with_neighbours == pytest.approx(alone)
    assert with_neighbours[2:] == pytest.approx((2.0 * math.cos(0.4), 2.0 * math.sin(0.4)))


def test_goal_attraction_only_turns_towards_the_goal():
    p = LDParams(V=0.1, N=4, C=0.7, M=2.0, K0=0.04, K1=1.0, K2=0.0, P=1.0)
    left, right, cx, cy = step(p, goal=1.0)  # first cycle: CoM' = CoM, dCoM = 0
    assert (cx, cy) == pytest.approx((math.cos(1.0), math.sin(1.0)))
    assert (left, right) == pytest.approx((0.1 - 0.04, 0.1 + 0.04))


def test_neighbours_beyond_m_or_past_n_are_ignored():
    p = LDParams(V=0.1, N=1, C=0.5, M=1.0, K0=0.05, K1=1.0, K2=0.0, P=1.0)
    only_first = step(p, ranges=[0.8, 0.9], bearings=[1.0, -1.0])
    assert only_first[2:] == pytest.approx((1.0 + 0.3 * math.cos(1.0), 0.3 * math.sin(1.0)))
    p_far = p.replace(N=2)
    beyond_m = step(p_far, ranges=[0.8, 1.5], bearings=[1.0, -1.0])
    assert beyond_m[2:] == pytest.approx((1.0 + 0.15 * math.cos(1.0), 0.15 * math.sin(1.0)))


def test_wheel_speeds_saturate():
    p = LDParams(V=0.3, N=4, C=0.3, M=0.5, K0=0.2, K1=4.0, K2=2.0, P=3.0)
    left, right, _, _ = step(p, goal=0.0)
    assert left == right == MAX_WHEEL  # (0.3) * (0.5 + 2*3)/0.5 = 3.9 m/s unsaturated
    left, right, _, _ = step(p, goal=math.pi / 2)
    assert abs(left) <= MAX_WHEEL and abs(right) <= MAX_WHEEL and right == MAX_WHEEL and left == -MAX_WHEEL


def test_zero_vector_has_angle_zero():
    assert vector_angle(0.0, 0.0) == 0.0
    assert vector_angle(0.0, 1.0) == pytest.approx(math.pi / 2)


def test_centring_controller_has_no_alignment_term():
    p = LDParams(V=0.1, N=4, C=0.7, M=2.0, K0=0.05, K1=0.0, K2=0.0, P=1.0)
    left, right, _, _ = step(p, goal=0.2, prev=(1.0, 0.0), controller=CONTROLLER_CENTRING)
    assert left == pytest.approx(right)  # K1 = 0 and no dCoM term: no turn


@pytest.mark.parametrize("sensor, expect_turn", [(0, "right"), (1, "right"), (2, "left"), (3, "left")])
def test_collision_avoidance_turns_away_from_the_side_that_sees(sensor, expect_turn):
    p = LDParams(V=0.2, N=4, C=0.7, M=2.0, K0=0.05, K1=1.0, K2=0.5, P=1.0)
    ir = CLEAR.copy()
    ir[sensor] = 0.12
    left, right, _, _ = step(p, goal=0.0, ir=ir)
    assert (left > right) if expect_turn == "right" else (right > left)
    if IR_FRONT[sensor]:
        assert left == pytest.approx(-right)  # front blocked: spin in place
    else:
        assert left > 0 and right > 0  # side only: veer away while driving on


def test_collision_avoidance_preempts_flock_centring_and_ignores_far_readings():
    p = LDParams(V=0.2, N=4, C=0.7, M=2.0, K0=0.05, K1=1.0, K2=0.5, P=1.0)
    far = CLEAR.copy()
    far[1] = TRIGGER + 0.01
    assert step(p, goal=0.5, ir=far) == pytest.approx(step(p, goal=0.5))


def test_odometry_midpoint_frame():
    # Driving an arc: displacement expressed in the frame rotated by dh/2 points straight ahead.
    dh = 0.4
    radius = 2.0
    x1, y1 = radius * math.sin(dh), radius * (1 - math.cos(dh))
    got_dh, ex, ey = odometry_delta(0.0, 0.0, 0.0, x1, y1, dh)
    assert got_dh == pytest.approx(dh)
    assert ey == pytest.approx(0.0, abs=1e-12) and ex == pytest.approx(math.hypot(x1, y1))
    assert odometry_delta(0, 0, 3.0, 0, 0, -3.0)[0] == pytest.approx(2 * math.pi - 6.0)


def test_hold_spin_keeps_the_spin_direction_until_the_front_is_clear():
    """Squarely facing a wall, the two front sensors alternate as the nearer one.

    Without the hold the spin flips every cycle (the robot dithers in place); with it the robot keeps
    turning one way.
    """
    p = LDParams.default()
    facing_wall = [np.array([0.8, 0.20, 0.21, 0.8]), np.array([0.8, 0.21, 0.20, 0.8])] * 3
    for hold, expected in ((False, [-1.0, 1.0] * 3), (True, [-1.0] * 6)):
        spin, spins = 0.0, []
        for ir in facing_wall:
            left, right, _, _, spin = step_with_spin(p, ir=ir, spin_prev=spin, hold_spin=hold)
            assert left == pytest.approx(-right) and abs(left) == pytest.approx(AVOID)
            assert math.copysign(1.0, right) == spin  # right wheel forward: counter-clockwise (+1)
            spins.append(spin)
        assert spins == expected, hold
        # front clear: no spin, and the next blocked front chooses afresh (nearer right sensor: turn left)
        *_, spin = step_with_spin(p, spin_prev=spin, hold_spin=hold)
        assert spin == 0.0
        *_, spin = step_with_spin(p, ir=np.array([0.8, 0.21, 0.20, 0.8]), spin_prev=spin, hold_spin=hold)
        assert spin == 1.0
    # a side-only reading veers, never spins
    *_, spin = step_with_spin(p, ir=np.array([0.2, 0.8, 0.8, 0.8]), spin_prev=1.0, hold_spin=True)
    assert spin == 0.0
