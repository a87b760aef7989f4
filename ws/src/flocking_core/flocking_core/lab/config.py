"""Settings, errors and the report of a reposition (world frame, metres, radians, seconds)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any


class RepositionError(ValueError):
    """Bad inputs to a reposition, or no collision-free plan was found; the message names the robot."""


@dataclass(frozen=True)
class RepositionConfig:
    """How a reposition plans and drives; every field is checked on construction (ValueError names it).

    Distances m, angles rad, times s, speeds m/s (wheel speeds are limited by the robot model).
    """

    timeout_s: float = 90.0  # give up after this long
    position_tolerance: float = 0.05  # arrived: centre within this of the target
    heading_tolerance: float = math.radians(10.0)  # arrived: heading within this of the target
    lost_timeout_s: float = 1.0  # give up when a robot is unseen for longer than this
    cell: float = 0.1  # planning grid cell
    plan_speed: float = 0.2  # reference speed along a planned path
    obstacle_margin: float = 0.04  # clearance beyond the radius kept from obstacles and walls in transit
    moving_margin: float = 0.06  # separation beyond 2 radii while both robots of a pair move
    static_margin: float = 0.03  # separation beyond 2 radii while at most one of the pair moves
    tracking_tolerance: float = 0.03  # the plan clock stops while any robot is farther from its reference
    settle_fraction: float = 0.4  # a robot counts as there within this fraction of the tolerances
    collision_margin: float = 0.02  # measured overlap beyond noise that counts as an apparent collision
    horizon_s: float = 300.0  # longest plan considered
    priority_orders: int = 12  # priority orders tried before giving up
    seed: int = 0  # of the random priority orders
    latency_s: float = 0.0  # from a command leaving to a pose that shows its effect (camera, tracker, network)

    def __post_init__(self) -> None:
        positive = {"timeout_s", "position_tolerance", "heading_tolerance", "lost_timeout_s", "cell",
                    "plan_speed", "tracking_tolerance", "horizon_s"}
        for item in fields(self):
            value = getattr(self, item.name)
            if item.name in ("priority_orders", "seed"):
                if isinstance(value, bool) or not isinstance(value, int) or value < (1 if item.name != "seed" else 0):
                    raise ValueError(f"RepositionConfig.{item.name} must be a positive integer, got {value!r}")
                continue
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            if not ok or value < 0.0 or (item.name in positive and value <= 0.0):
                kind = "positive" if item.name in positive else "non-negative"
                raise ValueError(f"RepositionConfig.{item.name} must be a finite {kind} number, got {value!r}")
        if not 0.0 < self.settle_fraction <= 1.0:
            raise ValueError(f"RepositionConfig.settle_fraction must be in (0, 1], got {self.settle_fraction!r}")
        if self.heading_tolerance >= math.pi:
            raise ValueError(f"RepositionConfig.heading_tolerance must be below pi, got {self.heading_tolerance!r}")
        if self.static_margin > self.moving_margin:
            raise ValueError("RepositionConfig.static_margin must not exceed moving_margin")


@dataclass(frozen=True)
class RepositionReport:
    """Outcome of a reposition: errors are those of the last tracked poses (m, degrees)."""

    success: bool
    elapsed_s: float
    message: str  # "" on success; otherwise names every robot that did not get there and why
    per_robot: list[dict[str, Any]] = field(default_factory=list)  # robot_id, arrived, position_error_m, ...
    max_position_error_m: float = math.nan
    max_heading_error_deg: float = math.nan

    def as_dict(self) -> dict[str, Any]:
        """Return the report as plain JSON-ready types."""
        return asdict(self)
