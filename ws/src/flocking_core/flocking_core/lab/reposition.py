"""Driving every robot from where a trial left it to its next start pose (world frame, m, rad, s).

``Repositioner.start`` plans all motions at once (``plan``: prioritised space-time A* on a grid);
``step`` follows them (``follow``) from tracked poses at about 10 Hz and returns wheel speeds.

Why it cannot deadlock: the plan is a complete, conflict-free schedule fixed before any robot moves
(every robot's path ends at its target at a known plan time and the targets stay reserved), so no
robot ever waits for another at run time. Execution has a single plan clock that only pauses while
some robot is farther than the tracking tolerance from its reference; a paused reference is fixed,
each robot converges to its own reference without regard to the others, so the clock always
resumes. The only ways not to finish are outside the plan (a robot stuck, unseen or colliding),
and those end the reposition by the timeout, the lost timeout or the collision check, with a report.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from flocking_core.lab.config import RepositionConfig, RepositionError, RepositionReport
from flocking_core.lab.follow import (
    DOCK_RADIUS,
    UNDOCK_RADIUS,
    align_wheels,
    carry,
    clock_rate,
    next_directions,
    reference,
    tolerances,
    track_wheels,
    wrap,
)
from flocking_core.lab.grid import PlanGrid, clearance
from flocking_core.lab.plan import HARD_GAP, Plan, Planner, separated
from flocking_core.world.layout import RobotModel, World, load_robot, load_world

FACE_GO = math.cos(math.radians(25.0))  # a robot facing its path this well lets the clock run
FACE_STOP = math.cos(math.radians(60.0))  # one facing it worse stops the clock
FILTER_GAIN = 0.35  # share of each tracked pose's surprise taken into the estimate
FILTER_RESET = 0.08  # m: a tracked pose this far from the prediction replaces the estimate
LAG_KEEP = 20  # commands kept to carry a lagged pose to now (latency_s up to 20 control periods)

__all__ = ["Repositioner", "RepositionConfig", "RepositionReport", "RepositionError"]


def _check_array(name: str, value: np.ndarray, n: int | None) -> np.ndarray:
    """``value`` as a float (n, 3) array of poses; RepositionError naming the first bad robot."""
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3 or (n is not None and array.shape[0] != n) or len(array) == 0:
        want = f"({n}, 3)" if n is not None else "(n, 3) with n >= 1"
        raise RepositionError(f"{name} must have shape {want} (x, y, heading), got {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array).all(axis=1))
    if bad.size:
        raise RepositionError(f"robot {bad[0]}: {name} {array[bad[0]].tolist()} is not finite")
    return array


class Repositioner:
    """Plans and drives a reposition; see the module doc for the guarantees."""

    def __init__(self, world: World | str, robot: RobotModel | str = "moorebot",
                 config: RepositionConfig | None = None) -> None:
        self.world = load_world(world)
        self.robot = load_robot(robot)
        self.config = config or RepositionConfig()
        c = self.config
        self.grid = PlanGrid(self.world, self.robot, c.cell, c.obstacle_margin, c.plan_speed)
        self.planner = Planner(self.grid, self.robot, c)
        self.plan: Plan | None = None
        self.tau = 0.0
        self._report: RepositionReport | None = None

    @property
    def done(self) -> bool:
        """True once every robot arrived or the reposition gave up (see ``report``)."""
        return self._report is not None

    @property
    def report(self) -> RepositionReport:
        """The outcome so far (final once ``done``)."""
        if self._report is not None:
            return self._report
        return self._make_report(False, "repositioning in progress" if self.plan else "not started")

    def _check_targets(self, targets: np.ndarray) -> None:
        """RepositionError naming a target outside the arena, in an obstacle or on another target."""
        r = self.robot.radius
        room = clearance(self.world, targets[:, :2])
        for i in np.flatnonzero(room < r - 1e-9):
            x, y = targets[i, :2]
            inside = 0.0 <= x <= self.world.arena_side and 0.0 <= y <= self.world.arena_side
            where = "overlapping an obstacle or a wall" if inside else "outside the arena"
            raise RepositionError(f"robot {i}: target ({x:.3f}, {y:.3f}) is {where} "
                                  f"(clearance {room[i]:.3f} m < radius {r} m)")
        gaps = np.hypot(*(targets[:, None, :2] - targets[None, :, :2]).transpose(2, 0, 1))
        np.fill_diagonal(gaps, np.inf)
        i, j = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
        if gaps[i, j] < 2.0 * r + HARD_GAP:
            raise RepositionError(f"robots {min(i, j)} and {max(i, j)}: targets {gaps[i, j]:.3f} m apart are too "
                                  f"close (robots need {2 * r + HARD_GAP:.3f} m)")

    def start(self, poses: np.ndarray, targets: np.ndarray, t: float) -> None:
        """Plan the reposition from tracked poses (n, 3) to targets (n, 3) at time t (s).

        RepositionError when inputs are bad or no collision-free plan exists; the message names the robot.
        """
        poses = _check_array("pose", poses, None)
        targets = _check_array("target", targets, len(poses))
        if not math.isfinite(t):
            raise RepositionError(f"start time must be finite, got {t!r}")
        self._check_targets(targets)
        c = self.config
        pos_err, head_err = self._errors(poses, targets)
        self.at_target = (pos_err <= c.settle_fraction * c.position_tolerance) & \
            (head_err <= c.settle_fraction * c.heading_tolerance)
        # A robot already there keeps its position: the others are planned around it.
        self.goals = np.where(self.at_target[:, None], poses[:, :2], targets[:, :2])
        starts = separated(poses[:, :2], 2.0 * self.robot.radius + 1e-3)
        self.plan = self.planner.plan(starts, self.goals, self.at_target)
        self.targets = targets
        self.next_dir = next_directions(self.plan)
        moves = np.hypot(*np.diff(self.plan.paths, axis=1).transpose(2, 0, 1)) > 1e-9
        self.departs = np.where(moves.any(axis=1), moves.argmax(axis=1), self.plan.paths.shape[1])  # tick
        self.n = len(poses)
        self.tau = 0.0
        self.rate = 0.0
        self.tol = np.full(len(poses), c.tracking_tolerance)
        self.t0 = self.last_t = float(t)
        self.last_seen = np.full(self.n, float(t))
        self.last_pose = poses.copy()
        self.estimate = poses.copy()  # filtered poses (follow.blend), predicted to now
        self.lagged = poses.copy()  # the same, as of latency_s ago (what the tracked poses show)
        self.sent: deque[np.ndarray] = deque(maxlen=LAG_KEEP)  # the last wheel commands returned
        self.command = np.zeros((len(poses), 2))  # the last wheel speeds returned, m/s
        self.docked = np.zeros(self.n, dtype=bool)
        self._report = None

    @staticmethod
    def _errors(poses: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and absolute heading (rad) errors of poses against targets."""
        return (np.hypot(poses[:, 0] - targets[:, 0], poses[:, 1] - targets[:, 1]),
                np.abs(wrap(poses[:, 2] - targets[:, 2])))

    def step(self, t: float, poses: np.ndarray) -> np.ndarray:
        """Wheel speeds (n, 2) m/s (left, right) for tracked poses (n, 3) at time t (s); NaN rows: unseen."""
        if self.plan is None:
            raise RepositionError("step() before start()")
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape != (self.n, 3):
            raise RepositionError(f"poses must have shape ({self.n}, 3), got {poses.shape}")
        wheels = np.zeros((self.n, 2))
        if self.done:
            return wheels
        seen = np.isfinite(poses).all(axis=1)
        dt = max(float(t) - self.last_t, 0.0)
        self.last_t = float(t)
        self.last_seen[seen] = t
        self.estimate = self._estimate(poses, dt)
        self.last_pose[seen] = self.estimate[seen]
        poses = np.where(seen[:, None], self.estimate, np.nan)
        if self._give_up(t, seen):
            return self._sent(wheels)
        # The clock moves on by what the last commands were for, then sets its next rate from how
        # far each robot is from where it was sent.
        self.tau += self.rate * dt / self.plan.tick_s
        refs = self._references(poses)
        errors = np.where(seen, np.hypot(*(poses[:, :2] - refs).T), np.nan)
        self.tol = tolerances(refs, self.robot.radius, self.config.tracking_tolerance)
        self.rate = min(clock_rate(errors, self.tol), self._heading_rate(poses, seen))
        if self._arrived(seen):
            return self._sent(wheels)
        return self._sent(self._wheels(poses, seen))

    def _sent(self, wheels: np.ndarray) -> np.ndarray:
        """Remember ``wheels`` (n, 2) m/s as the command now going out (for the filter) and return it."""
        self.command = wheels
        self.sent.append(wheels)
        return wheels

    def _estimate(self, measured: np.ndarray, dt: float) -> np.ndarray:
        """Filter the tracked poses (n, 3) and predict them ``latency_s`` on (``follow.carry``)."""
        self.lagged, now = carry(self.lagged, list(self.sent), measured, dt, self.config.latency_s,
                                 self.robot.wheel_base, FILTER_GAIN, FILTER_RESET)
        return now

    def _heading_rate(self, poses: np.ndarray, seen: np.ndarray) -> float:
        """Clock rate (0..1) allowed by the headings: a robot about to move must first face its path.

        A robot that has to turn in place would fall behind within the next control period, before
        the tracking errors could show it.
        """
        assert self.plan is not None
        _, ahead = reference(self.plan, self.tau)
        going = seen & (np.hypot(ahead[:, 0], ahead[:, 1]) > 1e-6)
        if not going.any():
            return 1.0
        facing = np.cos(poses[going, 2] - np.arctan2(ahead[going, 1], ahead[going, 0]))
        return float(np.clip((facing - FACE_STOP) / (FACE_GO - FACE_STOP), 0.0, 1.0).min())

    def _references(self, poses: np.ndarray) -> np.ndarray:
        """Give the reference positions (n, 2) m at the plan time; a robot not yet departed is its own.

        Its start in the plan is one noisy tracked pose: driving onto it could push a robot into a
        neighbour it touches, and waiting where it is changes nothing the plan relies on.
        """
        assert self.plan is not None
        refs, _ = reference(self.plan, self.tau)
        waiting = (self.tau <= self.departs) & np.isfinite(poses).all(axis=1)
        return np.where(waiting[:, None], np.nan_to_num(poses[:, :2]), refs)

    def _give_up(self, t: float, seen: np.ndarray) -> bool:
        """Finish unsuccessfully on a lost robot, an apparent collision or the timeout; True if so."""
        c = self.config
        unseen_for = t - self.last_seen
        lost = np.flatnonzero(unseen_for > c.lost_timeout_s)
        if lost.size:
            self._finish(False, "; ".join(f"robot {i} lost by the tracker for {unseen_for[i]:.1f} s during "
                                          f"repositioning" for i in lost))
            return True
        clash = self._collision(seen)
        if clash:
            self._finish(False, clash)
            return True
        if t - self.t0 >= c.timeout_s - 1e-6:
            self._finish(False, f"timed out after {t - self.t0:.1f} s: " + self._missing())
            return True
        return False

    def _collision(self, seen: np.ndarray) -> str:
        """Describe an apparent collision among the seen robots or with an obstacle; "" if none."""
        r, margin = self.robot.radius, self.config.collision_margin
        idx = np.flatnonzero(seen)
        p = self.last_pose[idx, :2]
        gaps = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(gaps, np.inf)
        if gaps.size and gaps.min() < 2.0 * r - margin:
            a, b = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
            return f"apparent collision: robots {idx[min(a, b)]} and {idx[max(a, b)]} are {gaps[a, b]:.3f} m apart"
        room = clearance(self.world, p)
        if room.size and room.min() < r - margin:
            k = int(np.argmin(room))
            return f"apparent collision: robot {idx[k]} overlaps an obstacle by {r - room[k]:.3f} m"
        return ""

    def _arrived(self, seen: np.ndarray) -> bool:
        """Finish successfully once every robot is seen, at the end of its path and within the tolerances."""
        c = self.config
        assert self.plan is not None
        pos_err, head_err = self._errors(self.last_pose, self.targets)
        there = seen & (self.tau >= self.plan.ends) & (pos_err <= c.settle_fraction * c.position_tolerance) \
            & (head_err <= c.settle_fraction * c.heading_tolerance)
        there |= seen & self.at_target & (pos_err <= c.position_tolerance) & (head_err <= c.heading_tolerance)
        if there.all():
            self._finish(True, "")
            return True
        return False

    def _wheels(self, poses: np.ndarray, seen: np.ndarray) -> np.ndarray:
        """Commands of the seen robots: track the reference, or dock (drive on, then turn) at the end."""
        assert self.plan is not None
        refs, ref_vel = reference(self.plan, self.tau)
        refs = self._references(poses)
        resting = np.hypot(ref_vel[:, 0], ref_vel[:, 1]) < 1e-6
        steer = self.next_dir[:, min(int(self.tau), self.next_dir.shape[1] - 1)]
        ref_vel = ref_vel * self.rate  # the reference moves only as fast as the clock
        ended = self.tau >= self.plan.ends
        gap = np.hypot(*(poses[:, :2] - self.goals).T)
        # Dock and stay docked well inside the tracking tolerance, or the clock would wait on a docked robot.
        dock, undock = np.minimum(DOCK_RADIUS, 0.6 * self.tol), np.minimum(UNDOCK_RADIUS, 0.9 * self.tol)
        self.docked = ended & np.where(self.docked, gap <= undock, gap <= dock)
        safe = np.where(seen[:, None], poses, 0.0)
        b, vmax = self.robot.wheel_base, self.robot.max_wheel_speed
        wheels = np.where(self.docked[:, None], align_wheels(safe, self.targets[:, 2], b, vmax),
                          track_wheels(safe, refs, ref_vel, steer, resting, ended, self.tol, b, vmax))
        return np.where(seen[:, None], wheels, 0.0)

    def _missing(self) -> str:
        """Every robot not there, with its position and heading error."""
        pos_err, head_err = self._errors(self.last_pose, self.targets)
        c = self.config
        out = [f"robot {i} is {pos_err[i]:.3f} m / {math.degrees(head_err[i]):.1f} deg from its target"
               for i in range(self.n) if pos_err[i] > c.position_tolerance or head_err[i] > c.heading_tolerance]
        return "; ".join(out) or "every robot is within the tolerances but not settled"

    def _finish(self, success: bool, message: str) -> None:
        self._report = self._make_report(success, message)

    def _make_report(self, success: bool, message: str) -> RepositionReport:
        """Build a report from the last tracked poses."""
        if self.plan is None:
            return RepositionReport(False, 0.0, message)
        c = self.config
        pos_err, head_err = self._errors(self.last_pose, self.targets)
        per_robot = [{"robot_id": i, "position_error_m": float(pos_err[i]),
                      "heading_error_deg": float(math.degrees(head_err[i])),
                      "arrived": bool(pos_err[i] <= c.position_tolerance and head_err[i] <= c.heading_tolerance)}
                     for i in range(self.n)]
        return RepositionReport(success, self.last_t - self.t0, message, per_robot, float(pos_err.max()),
                                float(math.degrees(head_err.max())))
