"""What ``TrialClient`` returns and raises: a trial's outcome, a service's reply, the client's errors."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


class TrialRejected(ValueError):
    """The trial manager rejected a goal (the message says why) or aborted the trial."""


class GraphLost(RuntimeError):
    """The graph stopped answering during a trial (the message names what disappeared)."""


@dataclass(frozen=True)
class Reply:
    """A service's answer: success flag and message."""

    success: bool
    message: str


@dataclass(frozen=True)
class TrialOutcome:
    """A trial's result as the graph scored it: T (s), D (m), I (m), C, completion, failures."""

    T: float
    D: float
    I: float  # noqa: E741 (the paper's name)
    C: float
    completed: bool
    failures: int
    robots: list[dict] = field(repr=False)
    bag_path: str = ""
    message: str = ""
    wall_s: float = 0.0
    pose_source: str = ""  # the node(s) that published the poses it was scored from
    true_C: float = math.nan  # the same trial scored from the simulator's ground truth (NaN without one)
    true_T: float = math.nan
    true_D: float = math.nan
    true_I: float = math.nan
    tracking: dict | None = None  # tracking scores against ground truth (id_switches, tracks_lost, ...)
    reposition: dict | None = None  # how the robots got to their start poses (mode; drive: time, errors)

    @property
    def failed_at(self) -> np.ndarray:
        """Failure time (s) of each robot, NaN for those that never failed."""
        return np.array([r["failure_time"] if r["failed"] else np.nan for r in self.robots])

    @property
    def entered_at(self) -> np.ndarray:
        """Time (s) each robot entered B, NaN for those that never did."""
        return np.array([r["goal_time"] if r["reached_goal"] else np.nan for r in self.robots])
