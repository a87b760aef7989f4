"""Following a plan: the shared plan clock and each robot's wheel commands (world frame, m, rad, s).

Every robot tracks the point its path reaches at the shared plan time ``tau``. The clock advances
at full rate while every robot is within half the tracking tolerance of its reference, slows to a
stop as the worst one approaches the tolerance, and stops while any robot is unseen. So wherever
the plan keeps two robots ``d`` apart, the robots are at least ``d - 2 * tolerance`` apart (plus
what one control period adds), however much one of them lags.

A robot whose path has ended docks: it drives onto its target until within ``DOCK_RADIUS``, then
turns in place to the target heading (a disc turning in place sweeps nothing).
"""
from __future__ import annotations

import math

import numpy as np

from flocking_core.lab.plan import Plan
from flocking_core.ld.actuation import limit_wheels, twist_to_wheels

K_ALONG = 3.0  # 1/s: speed per metre of error along the heading
K_TURN = 3.0  # 1/s: turn rate per radian of bearing error
K_HEADING = 3.0  # 1/s: turn rate per radian of heading error when docked
TURN_IN_PLACE = math.radians(50.0)  # bearing error above which a robot only turns
CARROT = 0.12  # m: a robot steers at this far ahead of its reference along its path
HOLD_RADIUS = 0.004  # m: closer than this to its reference a robot does not translate
DOCK_RADIUS = 0.008  # m: a robot at the end of its path turns to its heading from within this
UNDOCK_RADIUS = 0.013  # m: a docked robot drifted farther drives back first
MIN_TOLERANCE = 0.009  # m: the tightest tracking tolerance the clock asks for
HEADING_DEADBAND = math.radians(1.5)
MAX_TURN_RATE = 2.0  # rad/s when turning to the heading


def wrap(angle: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped to [-pi, pi)."""
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


def reference(plan: Plan, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Each robot's reference position (n, 2) m and velocity (n, 2) m/s at plan time ``tau`` (ticks)."""
    last = plan.paths.shape[1] - 1
    k = min(int(math.floor(tau)), last)
    k1 = min(k + 1, last)
    f = min(max(tau - k, 0.0), 1.0)
    p0, p1 = plan.paths[:, k], plan.paths[:, k1]
    return p0 + (p1 - p0) * f, (p1 - p0) / plan.tick_s


def next_directions(plan: Plan) -> np.ndarray:
    """(n, ticks + 1, 2): unit direction of each robot's next move from each tick on (zero after its last)."""
    steps = np.diff(plan.paths, axis=1)
    moving = np.hypot(steps[..., 0], steps[..., 1]) > 1e-9
    out = np.zeros_like(plan.paths)
    for k in range(steps.shape[1] - 1, -1, -1):
        out[:, k] = np.where(moving[:, k, None], unit(steps[:, k]), out[:, k + 1])
    return out


def unit(vectors: np.ndarray) -> np.ndarray:
    """Rows of ``vectors`` (n, 2) scaled to unit length; zero rows (below 1e-6) stay zero."""
    norm = np.hypot(vectors[:, 0], vectors[:, 1])[:, None]
    return np.where(norm > 1e-6, vectors / np.maximum(norm, 1e-12), 0.0)


def tolerances(refs: np.ndarray, radius: float, tolerance: float) -> np.ndarray:
    """Each robot's tracking tolerance (n,) m: half its reference's clearance to the nearest other one.

    Between ``MIN_TOLERANCE`` and ``tolerance``, so two robots whose references are d apart are at
    least d - (the two tolerances) >= 2 radii apart where the plan keeps d >= 2 radii + 2 MIN_TOLERANCE.
    """
    clear = _gaps(refs).min(axis=1, initial=np.inf) - 2.0 * radius
    return np.clip(0.5 * clear, MIN_TOLERANCE, tolerance)


def _gaps(points: np.ndarray) -> np.ndarray:
    """(n, n) distances (m) between points (n, 2), inf on the diagonal."""
    gaps = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(gaps, np.inf)
    return gaps


def clock_rate(errors: np.ndarray, tolerance: np.ndarray) -> float:
    """Rate (0..1) of the plan clock from the tracking errors (n,) m against tolerances (n,) m.

    Full rate while every error is below half its tolerance, zero from the tolerance on; NaN
    (an unseen robot) stops the clock.
    """
    if errors.size == 0:
        return 1.0
    if not np.isfinite(errors).all():
        return 0.0
    return float(np.clip((tolerance - errors) / (0.5 * tolerance), 0.0, 1.0).min())


def track_wheels(poses: np.ndarray, refs: np.ndarray, ref_vel: np.ndarray, steer_dir: np.ndarray,
                 resting: np.ndarray, final: np.ndarray, tolerance: np.ndarray, wheel_base: float,
                 max_speed: float) -> np.ndarray:
    """Wheel speeds (n, 2) m/s that bring each pose (x, y, heading) onto its moving reference point.

    Speed follows the reference ``refs`` (n, 2) m and its velocity ``ref_vel`` (n, 2) m/s; steering
    aims at a carrot ``CARROT`` m ahead of the reference along ``steer_dir`` (n, 2) unit vectors
    (the path's next direction; zero at its end), so a robot on a reference that rests (``resting``)
    turns in place to where it will go next. A robot farther from its reference than 2 HOLD_RADIUS
    (resting) or half its ``tolerance`` (n,) m (moving) heads for the reference point itself, so a
    robot the clock waits for always closes its error. Drives backwards onto a ``final`` (n,) reference that
    is behind and near; turns in place when far off the bearing.
    """
    error = refs - poses[:, :2]
    # Far off its reference (the clock may be waiting for it), a robot makes for the reference itself.
    off = np.hypot(error[:, 0], error[:, 1]) > np.where(resting, 2.0 * HOLD_RADIUS, 0.5 * tolerance)
    aim = error + np.where(off[:, None], 0.0, CARROT * steer_dir)
    dist = np.hypot(aim[:, 0], aim[:, 1])
    heading = poses[:, 2]
    bearing = wrap(np.arctan2(aim[:, 1], aim[:, 0]) - heading)
    reverse = final & (np.cos(bearing) < -0.2) & (dist < 0.08)  # back onto a near, fixed point
    bearing = np.where(reverse, wrap(bearing + math.pi), bearing)
    ux, uy = np.cos(heading), np.sin(heading)
    along = error[:, 0] * ux + error[:, 1] * uy
    linear = ref_vel[:, 0] * ux + ref_vel[:, 1] * uy + K_ALONG * along
    linear = np.where(np.abs(bearing) > TURN_IN_PLACE, 0.0, linear * np.cos(bearing))
    linear = np.where(resting & (np.hypot(error[:, 0], error[:, 1]) <= HOLD_RADIUS), 0.0, linear)
    angular = np.where(dist > HOLD_RADIUS, K_TURN * bearing, 0.0)
    left, right = twist_to_wheels(linear, angular, wheel_base)
    return scale_wheels(np.stack([left, right], axis=1), max_speed)


def align_wheels(poses: np.ndarray, headings: np.ndarray, wheel_base: float, max_speed: float) -> np.ndarray:
    """Wheel speeds (n, 2) m/s turning each robot in place towards its target heading (rad)."""
    error = wrap(headings - poses[:, 2])
    rate = np.clip(K_HEADING * error, -MAX_TURN_RATE, MAX_TURN_RATE)
    rate = np.where(np.abs(error) > HEADING_DEADBAND, rate, 0.0)
    left, right = twist_to_wheels(np.zeros_like(rate), rate, wheel_base)
    return scale_wheels(np.stack([left, right], axis=1), max_speed)


def scale_wheels(wheels: np.ndarray, max_speed: float) -> np.ndarray:
    """Scale each row (left, right) m/s down to the limit, keeping its curvature; then clip (limit_wheels)."""
    peak = np.abs(wheels).max(axis=1, keepdims=True)
    scale = np.where(peak > max_speed, max_speed / np.maximum(peak, 1e-12), 1.0)
    safe, _, _ = limit_wheels(wheels * scale, max_speed)
    return safe


def predict(poses: np.ndarray, wheels: np.ndarray, wheel_base: float, dt: float) -> np.ndarray:
    """Poses (n, 3) after driving wheel speeds (n, 2) m/s for dt s (differential drive, midpoint heading)."""
    linear = 0.5 * (wheels[:, 0] + wheels[:, 1])
    angular = (wheels[:, 1] - wheels[:, 0]) / wheel_base
    mid = poses[:, 2] + 0.5 * angular * dt
    return np.stack([poses[:, 0] + linear * dt * np.cos(mid), poses[:, 1] + linear * dt * np.sin(mid),
                     wrap(poses[:, 2] + angular * dt)], axis=1)


def blend(predicted: np.ndarray, measured: np.ndarray, gain: float, reset: float) -> np.ndarray:
    """Complementary filter: move each predicted pose (n, 3) ``gain`` of the way to its measurement.

    A measurement farther than ``reset`` m from the prediction (a push, a slip) is taken as it is;
    NaN rows (unseen) keep the prediction.
    """
    innovation = measured - predicted
    innovation[:, 2] = wrap(innovation[:, 2])
    out = predicted + gain * innovation
    out[:, 2] = wrap(out[:, 2])
    jump = np.hypot(innovation[:, 0], innovation[:, 1]) > reset
    out = np.where(jump[:, None], measured, out)
    return np.where(np.isfinite(measured).all(axis=1)[:, None], out, predicted)


def carry(lagged: np.ndarray, sent: list[np.ndarray], measured: np.ndarray, dt: float, latency: float,
          wheel_base: float, gain: float, reset: float) -> tuple[np.ndarray, np.ndarray]:
    """Blend tracked poses (n, 3) that show the robots ``latency`` s ago, and carry the estimate to now.

    ``lagged`` is the estimate of that moment, moved on by the command then in effect and blended
    with ``measured``; the commands ``sent`` since (the last ones, one per control period ``dt`` s)
    carry it to now. Returns (new lagged estimate, estimate now). Latency 0 is the plain filter.
    """
    lag = int(round(latency / dt)) if dt > 0.0 else 0
    applied = sent[-1 - lag] if len(sent) > lag else np.zeros((len(lagged), 2))
    lagged = blend(predict(lagged, applied, wheel_base, dt), measured, gain, reset)
    now = lagged
    for command in sent[len(sent) - lag:] if lag else []:
        now = predict(now, command, wheel_base, dt)
    return lagged, now
