"""Tracking robots by position: identities kept from frame to frame, never silently swapped.

World frame REP-103 (metres, radians). Each of the n robots has one track, initialised from the trial's
known start poses (a row of NaN: that robot's track starts LOST, e.g. an ArUco id not yet seen; a NaN
heading: not known yet). Per
frame, each active track (TRACKED or COASTING) predicts its position with constant velocity, and the
detections are assigned to the active tracks by ``scipy.optimize.linear_sum_assignment`` on the distance
to the prediction; a pair farther apart than ``gate_m`` is never made. In ArUco mode (``ids`` given) a
detection with id k goes to track k directly, if within the gate grown by
``max_speed`` times the time since track k was last seen (any distance when track k is LOST).

A track without a detection COASTS (its pose is the prediction) for up to ``coast_s`` and is then LOST
(its pose is NaN: no guess is ever published). Re-acquisition rule without ids: after the assignment,
the unassigned detections farther than ``gate_m`` from every active track's prediction are candidates
for the LOST tracks. A LOST robot may be within ``gate_m + drift_speed * age`` of its constant-velocity
prediction (age: time since it was last seen; the robots of a flock keep their course, so the
prediction is better than a disc of ``max_speed * age``). The LOST tracks and candidates are paired by
optimal assignment on the distance to the predictions, and a pair (j, d) is taken only if d is within
``reacquire_m`` of j's prediction and it is unambiguous: every other LOST track that may be at d, and
every other candidate within j's reach, is at least 1 / ``reacquire_ratio`` times as far. Otherwise the
track stays LOST (a swap is worse than a lost track: the trial fails a lost robot, it never gives one
robot's sensing to another). Detections left over (more markers than robots, a false blob, an
ambiguous one) are ignored and counted in ``extra``.

Heading: the marker's heading when it has one (``heading_from`` "marker" or "auto"), else the direction
of the smoothed velocity when faster than ``motion_speed`` ("motion", or "auto" for a track whose heading
is not known yet: neither its start pose nor its marker gave one; a robot may back up or spin, so a
heading marker missed in a frame keeps the last known heading), else the last heading.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

TRACKED, COASTING, LOST = 0, 1, 2
HEADING_SOURCES = ("marker", "motion", "auto")
_FAR = 1e9


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker settings: gate_m, reacquire_m (m), coast_s (s), max_speed, motion_speed, drift_speed (m/s)."""

    gate_m: float = 0.15
    coast_s: float = 0.5
    min_hits: int = 1  # consecutive detections before a re-acquired track counts as TRACKED
    heading_from: str = "auto"
    max_speed: float = 0.5
    motion_speed: float = 0.03  # below it the motion gives no heading
    velocity_gain: float = 0.5  # weight of the newest velocity measurement in the smoothed velocity
    reacquire_m: float = 0.5
    drift_speed: float = 0.15  # m/s: how far a LOST robot may stray from its constant-velocity prediction per s
    reacquire_ratio: float = 0.5  # a rival within 1/ratio times the pair's distance makes a re-acquisition ambiguous

    def __post_init__(self) -> None:
        for name in ("gate_m", "coast_s", "max_speed", "motion_speed", "reacquire_m", "drift_speed"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0.0:
                raise ValueError(f"TrackerConfig.{name} must be a finite number >= 0, got {value!r}")
        if not 0.0 < self.reacquire_ratio <= 1.0:
            raise ValueError(f"TrackerConfig.reacquire_ratio must be in (0, 1], got {self.reacquire_ratio!r}")
        if not 0.0 < self.velocity_gain <= 1.0:
            raise ValueError(f"TrackerConfig.velocity_gain must be in (0, 1], got {self.velocity_gain!r}")
        if not isinstance(self.min_hits, int) or self.min_hits < 1:
            raise ValueError(f"TrackerConfig.min_hits must be an integer >= 1, got {self.min_hits!r}")
        if self.heading_from not in HEADING_SOURCES:
            raise ValueError(f"TrackerConfig.heading_from must be one of {HEADING_SOURCES}, got {self.heading_from!r}")


@dataclass(frozen=True)
class TrackFrame:
    """One frame's tracks: poses (n,3) world (NaN when LOST), state (n,), age_s (n,) since last detection.

    ``detection`` (n,) is the index of the detection each track took (-1 for none); ``extra`` the number
    of detections ignored in this frame.
    """

    t: float
    poses: np.ndarray
    state: np.ndarray
    age_s: np.ndarray
    detection: np.ndarray
    extra: int


def _as_detections(detections: np.ndarray, ids: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """Validate ``detections`` (m,3) and ``ids`` (m,); drop rows with a non-finite position."""
    det = np.asarray(detections, dtype=float)
    if det.size == 0:
        det = det.reshape(0, 3)
    if det.ndim != 2 or det.shape[1] != 3:
        raise ValueError(f"detections must be an (m, 3) array of x, y, heading, got shape {det.shape}")
    keep = np.isfinite(det[:, :2]).all(axis=1)
    if ids is None:
        return det[keep], None
    marker = np.asarray(ids).reshape(-1)
    if marker.shape[0] != det.shape[0]:
        raise ValueError(f"ids has {marker.shape[0]} entries for {det.shape[0]} detections")
    return det[keep], marker[keep].astype(np.int64)


class PositionTracker:
    """Keep n robot identities from world-frame detections; see the module docstring for the rules."""

    def __init__(self, initial_poses: np.ndarray, config: TrackerConfig | None = None, t0: float = 0.0) -> None:
        poses = np.asarray(initial_poses, dtype=float)
        if poses.ndim != 2 or poses.shape[1] != 3 or poses.shape[0] < 1:
            raise ValueError(f"initial_poses must be an (n, 3) array, got shape {poses.shape}")
        unknown = ~np.isfinite(poses[:, :2]).all(axis=1)  # a robot not seen at the start: its track starts LOST
        if unknown.all():
            raise ValueError("initial_poses must have at least one row with a finite x and y")
        self.config = config or TrackerConfig()
        self.n = poses.shape[0]
        self.position = np.where(unknown[:, None], 0.0, poses[:, :2])  # last measured (m)
        self.velocity = np.zeros((self.n, 2))  # smoothed (m/s)
        self.heading = np.where(np.isfinite(poses[:, 2]), poses[:, 2], 0.0)
        self.seen = np.full(self.n, float(t0))  # time of the last detection (s)
        self.hits = np.full(self.n, self.config.min_hits)
        self.lost = unknown.copy()
        self.marked = np.isfinite(poses[:, 2])  # the heading is known (the start pose's, or a marker's since)
        self.t = float(t0)
        self.extra_total = 0

    def predict(self, t: float) -> np.ndarray:
        """Constant-velocity prediction (n,2) of every track's position at ``t`` (s)."""
        return self.position + self.velocity * (t - self.seen)[:, None]

    def update(self, t: float, detections_world: np.ndarray, ids: np.ndarray | None = None) -> TrackFrame:
        """Take one frame's detections (m,3: x, y, heading rad or NaN) at time ``t`` (s); ids for ArUco."""
        if not math.isfinite(t) or t < self.t:
            raise ValueError(f"frame time must be finite and not earlier than {self.t} s, got {t!r}")
        det, marker = _as_detections(detections_world, ids)
        self.t = float(t)
        predicted = self.predict(t)
        if marker is None:
            match = self._assign(det, predicted)
            self._reacquire(det, predicted, match)
        else:
            match = self._assign_ids(det, marker, predicted)
        for j in np.flatnonzero(match >= 0):
            self._correct(int(j), det[match[j]], t)
        age = t - self.seen
        self.lost |= age > self.config.coast_s
        state = np.where(self.lost, LOST, np.where((age > 0.0) | (self.hits < self.config.min_hits),
                                                   COASTING, TRACKED))
        poses = np.column_stack([predicted, self.heading])
        poses[match >= 0, :2] = self.position[match >= 0]
        poses[self.lost] = np.nan
        extra = len(det) - int((match >= 0).sum())
        self.extra_total += extra
        return TrackFrame(float(t), poses, state.astype(np.int64), age, match, extra)

    def _assign(self, det: np.ndarray, predicted: np.ndarray) -> np.ndarray:
        """Optimal gated assignment of detections to active tracks; (n,) detection index or -1."""
        match = np.full(self.n, -1, dtype=np.int64)
        active = np.flatnonzero(~self.lost)
        if len(det) == 0 or len(active) == 0:
            return match
        dist = np.linalg.norm(predicted[active, None, :] - det[None, :, :2], axis=2)
        cost = np.where(dist <= self.config.gate_m, dist, _FAR)
        rows, cols = linear_sum_assignment(cost)
        good = cost[rows, cols] < _FAR
        match[active[rows[good]]] = cols[good]
        return match

    def _reacquire(self, det: np.ndarray, predicted: np.ndarray, match: np.ndarray) -> None:
        """Give LOST tracks the unassigned detections that are unambiguously theirs (module docstring)."""
        cfg = self.config
        lost = np.flatnonzero(self.lost)
        free = np.setdiff1d(np.arange(len(det)), match[match >= 0])
        if len(lost) == 0 or len(free) == 0:
            return
        active = np.flatnonzero(~self.lost)
        if len(active):
            near = np.linalg.norm(predicted[active, None, :] - det[None, free, :2], axis=2).min(axis=0)
            free = free[near > cfg.gate_m]
        age = self.t - self.seen[lost]
        # where each lost robot may be: its prediction, give or take what its velocity may have changed
        reach = cfg.gate_m + cfg.drift_speed * age
        dist = np.linalg.norm(predicted[lost, None, :] - det[None, free, :2], axis=2)
        could = dist <= reach[:, None]
        rows, cols = linear_sum_assignment(np.where(could, dist, _FAR))
        for a, b in zip(rows, cols):
            if not could[a, b] or dist[a, b] > cfg.reacquire_m:
                continue
            row, col = could[a].copy(), could[:, b].copy()
            row[b], col[a] = False, False
            rivals = np.concatenate([dist[a][row], dist[:, b][col]])
            if rivals.size and rivals.min() * cfg.reacquire_ratio < dist[a, b]:
                continue  # another lost robot or another detection is nearly as likely: stay LOST
            j = lost[a]
            match[j] = free[b]
            self.lost[j] = False
            self.hits[j] = 0
            self.velocity[j] = 0.0
            self.seen[j] = self.t

    def _assign_ids(self, det: np.ndarray, marker: np.ndarray, predicted: np.ndarray) -> np.ndarray:
        """Give the detection with marker id k to track k if within the grown gate (anywhere if LOST); closest wins."""
        match = np.full(self.n, -1, dtype=np.int64)
        best = np.full(self.n, np.inf)
        gate = self.config.gate_m + self.config.max_speed * (self.t - self.seen)
        for index, k in enumerate(marker):
            if not 0 <= k < self.n:
                continue
            dist = float(np.hypot(*(det[index, :2] - predicted[k])))
            if (self.lost[k] or dist <= gate[k]) and dist < best[k]:
                best[k] = dist
                match[k] = index
        for k in np.flatnonzero((match >= 0) & self.lost):
            self.lost[k] = False
            self.hits[k] = 0
            self.velocity[k] = 0.0
            self.seen[k] = self.t
        return match

    def _correct(self, j: int, detection: np.ndarray, t: float) -> None:
        """Update track ``j`` with its detection (x, y, heading) at ``t``."""
        cfg = self.config
        dt = t - self.seen[j]
        if dt > 0.0:
            raw = (detection[:2] - self.position[j]) / dt
            speed = float(np.hypot(*raw))
            if speed > cfg.max_speed:
                raw *= cfg.max_speed / speed
            self.velocity[j] += cfg.velocity_gain * (raw - self.velocity[j])
        self.position[j] = detection[:2]
        self.seen[j] = t
        self.hits[j] += 1
        speed = float(np.hypot(*self.velocity[j]))
        if cfg.heading_from != "motion" and math.isfinite(detection[2]):
            self.heading[j] = detection[2]
            self.marked[j] = True
        elif (cfg.heading_from == "motion" or (cfg.heading_from == "auto" and not self.marked[j])) \
                and speed > cfg.motion_speed:
            self.heading[j] = math.atan2(self.velocity[j, 1], self.velocity[j, 0])
