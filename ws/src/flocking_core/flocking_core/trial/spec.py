"""What a trial is asked to do and what it returns: TrialSpec, TrialResult, Trajectory.

Shared by the batch engine, the stepped trial and the trial manager node; every field of a spec is
checked on construction (``SpecError``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flocking_core.ld.law import CONTROLLERS
from flocking_core.ld.params import LDParams

MAX_TIMEOUT = 36000.0  # s


class SpecError(ValueError):
    """A trial specification is out of range."""


def bounded(name: str, value: Any, low: float, high: float) -> float:
    """``value`` as a float if it is a finite number in [low, high]; SpecError naming ``name`` otherwise."""
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not number or not math.isfinite(value) or not low <= value <= high:
        raise SpecError(f"{name} must be a finite number in [{low}, {high}], got {value!r}")
    return float(value)


@dataclass(frozen=True)
class TrialSpec:
    """One trial to simulate. theta: failure probability per robot per failure period, in [0, 1]."""

    params: LDParams = field(default_factory=LDParams)
    theta: float = 0.0
    seed: int = 0
    timeout: float = 600.0  # s of simulated time
    record: bool = False  # keep the full trajectory
    controller: str = "ld"  # a name in flocking_core.ld.law.CONTROLLERS
    range_noise: float = 0.0  # m, standard deviation
    bearing_noise: float = 0.0  # rad, standard deviation

    def __post_init__(self) -> None:
        if not isinstance(self.params, LDParams):
            raise SpecError(f"params must be LDParams, got {type(self.params).__name__}")
        for name, low, high in (("theta", 0.0, 1.0), ("timeout", 1e-3, MAX_TIMEOUT),
                                ("range_noise", 0.0, 10.0), ("bearing_noise", 0.0, math.pi)):
            bounded(name, getattr(self, name), low, high)
        integer = isinstance(self.seed, (int, np.integer)) and not isinstance(self.seed, bool)
        if not integer or not 0 <= int(self.seed) < 2**63:
            raise SpecError(f"seed must be an integer in [0, 2**63), got {self.seed!r}")
        if self.controller not in CONTROLLERS:
            raise SpecError(f"unknown controller '{self.controller}' (known: {', '.join(CONTROLLERS)})")


@dataclass(frozen=True)
class Trajectory:
    """Recorded trial: poses[s, i] = (x, y, heading) in the world frame (m, rad) at time[s] (s)."""

    time: np.ndarray
    poses: np.ndarray
    failed_at: np.ndarray  # (n,) s, NaN for robots that never failed
    entered_at: np.ndarray  # (n,) s, NaN for robots that never entered B


@dataclass(frozen=True)
class TrialResult:
    """Outcome of one trial: T (s), D (m), I (m), C (cost), completed, failures, robot outcomes."""

    T: float
    D: float
    I: float  # noqa: E741 (the paper's name)
    C: float
    completed: bool
    failures: int
    failed_at: np.ndarray
    entered_at: np.ndarray
    path_length: np.ndarray
    trajectory: Trajectory | None = None
    remaining: float = math.nan  # m, ``loop.remaining_distance`` at the end (0 for a completed trial)
    start_remaining: float = math.nan  # m, the same at the start
