"""What the lab view knows about the robots and the trial, without ROS: poses, failures, tracks, status.

Poses are planar (x, y, heading) in the ``world`` frame (REP-103: m, m, rad counter-clockwise from
the world x axis). Robot k is row k. A robot is *seen* when its latest pose row is finite; a row of
NaN means the source (simulator or overhead tracker) does not see it. The last finite pose of a
robot that is no longer seen is kept, so the view can draw it grey where it was last seen.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

TRACK_STATES = ("TRACKED", "COASTING", "LOST")  # /tracker/tracks "state" codes 0, 1, 2

WORKING = (0.15, 0.55, 0.95, 1.0)  # RGBA in [0, 1]: a working robot, seen
COASTING = (0.95, 0.65, 0.1, 1.0)  # a working robot the tracker is coasting (predicted, not detected)
FAILED = (0.9, 0.1, 0.1, 1.0)  # a failed robot (stays where it stopped)
NOT_SEEN = (0.55, 0.55, 0.55, 0.6)  # a robot not seen now, drawn at its last seen pose


class BadInput(ValueError):
    """An input message that the view refuses (logged, rate-limited, and ignored)."""


@dataclass
class LabState:
    """The robots' latest poses, seen flags, failures and tracker states, and the latest trial status."""

    robots: int
    poses: np.ndarray = field(init=False)  # (robots, 3): last seen pose (x m, y m, heading rad); NaN = never seen
    seen: np.ndarray = field(init=False)  # (robots,) bool: seen in the latest pose message
    failed: np.ndarray = field(init=False)  # (robots,) bool: failed in the current trial
    track_state: np.ndarray = field(init=False)  # (robots,) int: tracker state, -1 = no tracks received
    stamp_ns: int = 0  # stamp of the latest pose message (ns)
    status: dict[str, Any] = field(default_factory=dict)  # latest /trial/status as a mapping
    tracks: dict[str, Any] = field(default_factory=dict)  # latest valid /tracker/tracks document

    def __post_init__(self) -> None:
        self.poses = np.full((self.robots, 3), np.nan)
        self.seen = np.zeros(self.robots, dtype=bool)
        self.failed = np.zeros(self.robots, dtype=bool)
        self.track_state = np.full(self.robots, -1, dtype=np.int64)

    def update_poses(self, poses: np.ndarray, stamp_ns: int) -> tuple[list[int], list[int]]:
        """Take a pose message's rows (n, 3); return (robots seen, robots with a broken row).

        A row of NaN is a robot not seen. A row with some but not all values finite, or an infinite
        value, is broken: that robot counts as not seen. A wrong number of rows raises BadInput and
        changes nothing.
        """
        if poses.shape != (self.robots, 3):
            raise BadInput(f"pose message has {poses.shape[0]} poses, expected {self.robots}: ignored")
        finite = np.isfinite(poses)
        seen = finite.all(axis=1)
        self.poses[seen] = poses[seen]
        self.seen = seen
        self.stamp_ns = stamp_ns
        broken = (finite.any(axis=1) & ~seen) | np.isinf(poses).any(axis=1)
        return np.flatnonzero(seen).tolist(), np.flatnonzero(broken).tolist()

    def fail(self, robot_id: int) -> None:
        """Mark ``robot_id`` failed until the next trial starts; BadInput if no such robot."""
        if not 0 <= robot_id < self.robots:
            raise BadInput(f"failure of robot {robot_id}, but the view has robots 0..{self.robots - 1}: ignored")
        self.failed[robot_id] = True

    def new_trial(self) -> None:
        """Start a new trial (``/sim/go`` cycle 0): no robot is failed any more."""
        self.failed[:] = False

    def update_tracks(self, text: str) -> None:
        """Take a ``/tracker/tracks`` JSON document; BadInput (state unchanged) if it is malformed."""
        try:
            doc = json.loads(text)
            state = doc["state"]
            codes = np.asarray(state, dtype=np.int64)
        except (ValueError, TypeError, KeyError) as error:
            raise BadInput(f"malformed tracks JSON ({type(error).__name__}: {error}): ignored") from None
        if not isinstance(doc, dict) or codes.shape != (self.robots,) or \
                not np.isin(codes, range(len(TRACK_STATES))).all():
            raise BadInput(f"tracks 'state' must be {self.robots} codes in 0..2, got {state!r:.80}: ignored")
        self.track_state = codes
        self.tracks = doc

    def colour(self, k: int) -> tuple[float, float, float, float]:
        """RGBA of robot ``k``: failed red, not seen grey, coasting amber, else working blue."""
        if self.failed[k]:
            return FAILED
        if not self.seen[k]:
            return NOT_SEEN
        return COASTING if self.track_state[k] == 1 else WORKING

    def drawn(self) -> list[int]:
        """Robots with a pose to draw (seen now or before)."""
        return np.flatnonzero(np.isfinite(self.poses[:, 0])).tolist()

    def label(self, k: int) -> str:
        """Text label of robot ``k``: its id, and its state when it is not working and seen."""
        if self.failed[k]:
            return f"{k} failed"
        return str(k) if self.seen[k] else f"{k} not seen"


def heading_quaternion(heading: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``heading`` (rad) about the world z axis."""
    return (0.0, 0.0, math.sin(0.5 * heading), math.cos(0.5 * heading))


def robot_frame(k: int) -> str:
    """TF frame of robot ``k``'s base (REP-105 base_link, one prefix per robot)."""
    return f"robot_{k}/base_link"
