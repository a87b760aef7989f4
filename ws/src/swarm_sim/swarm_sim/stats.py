"""Run statistics of the simulator node, published on ``~/stats`` (JSON) when a trial stops."""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np


@dataclass
class RunStats:
    """Wall-clock figures of the graph's turns (s), gathered over a trial."""

    latencies: list[float] = field(default_factory=list)  # sensor publication to command reception
    go_waits: list[float] = field(default_factory=list)  # SimCycle published to CycleGo received (the manager's turn)
    cmd_phases: list[float] = field(default_factory=list)  # inputs published to the last command (the LD nodes' turn)
    watchdog_stops: int = 0
    cycles_run: int = 0  # cycles stepped since the node started

    def start_trial(self) -> None:
        """Forget the command latencies and watchdog stops of an unfinished trial."""
        self.latencies = []
        self.watchdog_stops = 0

    def report(self, cycles: int) -> str:
        """Return the finished trial's figures as JSON (cycles, command latencies in ms) and reset them."""
        latency = np.asarray(self.latencies) * 1e3
        stats = {"cycles": cycles, "commands": int(latency.size),
                 "cmd_latency_ms_p50": float(np.percentile(latency, 50)) if latency.size else None,
                 "cmd_latency_ms_p99": float(np.percentile(latency, 99)) if latency.size else None,
                 "watchdog_stops": int(self.watchdog_stops),
                 "go_wait_ms_mean": 1e3 * float(np.mean(self.go_waits)) if self.go_waits else None,
                 "cmd_phase_ms_mean": 1e3 * float(np.mean(self.cmd_phases)) if self.cmd_phases else None}
        self.go_waits = []
        self.cmd_phases = []
        self.latencies = []
        self.watchdog_stops = 0
        return json.dumps(stats)
