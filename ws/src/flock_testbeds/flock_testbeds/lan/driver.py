"""Run trials from inside the workstation's namespace and report what happens as JSON lines.

    ip netns exec <ws> python -m flock_testbeds.lan.driver --robots 10 --world obs1

reads one JSON request a line on stdin and prints one JSON event a line on stdout (flushed):
  {"op": "ready", "robots": 9, "timeout": 60}     -> {"event": "ready", "t": ..., "ok": true}
  {"op": "trial", "seed": 3, "theta": 0.0, "watch": 2}
      -> {"event": "trial_start", "t": ...}, while it runs {"event": "wheels", "robot": 2, "moving": false, "t": ...}
         whenever the simulator's applied wheels of the watched robot change between zero and non-zero,
         then {"event": "trial", "seed": 3, "C": ..., "completed": ..., "status": {"0": [received, missed], ...}}
  {"op": "quit"}
``t`` is ``time.monotonic()`` (the same clock in every namespace of the machine). Errors are reported as
{"event": "error", "message": ...}. The process is a super client of the discovery server (its environment).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from flocking_interfaces.msg import RobotStatus, SimCycle
from flocking_ros.adapter import CLIENT
from trial_manager.client import TrialClient


def emit(event: str, **fields: Any) -> None:
    """Print one event line (with the monotonic time)."""
    print(json.dumps(dict(event=event, t=time.monotonic(), **fields)), flush=True)


class Driver:
    """A ``TrialClient`` that also watches the simulator's cycles and the LD nodes' status."""

    def __init__(self, robots: int, world: str, timeout: float) -> None:
        self.robots, self.world = robots, world
        self.client = TrialClient(timeout=timeout)
        self.watch = -1
        self.moving: bool | None = None
        self.status: dict[int, RobotStatus] = {}
        node = self.client.node
        node.create_subscription(SimCycle, "/sim/cycle", self._on_cycle, CLIENT)
        for k in range(robots):
            node.create_subscription(RobotStatus, f"/robot_{k}/status", self._on_status, CLIENT)

    def _on_cycle(self, msg: SimCycle) -> None:
        k = self.watch
        if k < 0 or k >= len(msg.left):
            return
        moving = bool(msg.left[k] != 0.0 or msg.right[k] != 0.0)
        if moving != self.moving:
            self.moving = moving
            emit("wheels", robot=k, moving=moving, cycle=msg.cycle)

    def _on_status(self, msg: RobotStatus) -> None:
        self.status[int(msg.robot_id)] = msg

    def spin(self, seconds: float) -> None:
        """Spin the client's executor for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.client.executor.spin_once(timeout_sec=0.05)

    def ready(self, robots: int | None, timeout: float) -> None:
        """Wait for the graph (trial manager, simulator and ``robots`` LD nodes)."""
        self.client.wait_ready(robots=self.robots if robots is None else robots, timeout=timeout)
        emit("ready", ok=True, seen=self.client.robots())

    def trial(self, seed: int, theta: float, watch: int, timeout: float, settle: float) -> None:
        """Run one trial; report the watched robot's wheels during it, then the outcome and the LD nodes' status."""
        self.watch, self.moving = watch, None
        self.status.clear()
        emit("trial_start", seed=seed)
        outcome = self.client.run_trial(world=self.world, theta=theta, seed=seed, timeout=timeout)
        self.watch = -1
        self.spin(settle)  # the LD nodes publish their status every second: take the trial's final counts
        status = {str(k): [int(s.cycles_received), int(s.cycles_missed), int(s.stale_stops), s.state]
                  for k, s in sorted(self.status.items())}
        emit("trial", seed=seed, theta=theta, C=outcome.C, T=outcome.T, D=outcome.D, I=outcome.I,
             true_C=outcome.true_C, pose_source=outcome.pose_source, completed=outcome.completed,
             failures=outcome.failures, wall_s=outcome.wall_s, message=outcome.message, status=status)

    def handle(self, request: dict[str, Any]) -> bool:
        """Carry one request out; return False on "quit"."""
        op = request.get("op")
        if op == "quit":
            return False
        if op == "ready":
            self.ready(request.get("robots"), float(request.get("timeout", 60.0)))
        elif op == "trial":
            self.trial(int(request["seed"]), float(request.get("theta", 0.0)), int(request.get("watch", -1)),
                       float(request.get("timeout", 0.0)), float(request.get("settle", 1.2)))
        elif op == "spin":
            self.spin(float(request.get("seconds", 1.0)))
            emit("spun")
        else:
            emit("error", message=f"unknown op {op!r}")
        return True


def main(argv: list[str] | None = None) -> int:
    """Serve requests from stdin until "quit" or end of input."""
    parser = argparse.ArgumentParser(prog="python -m flock_testbeds.lan.driver", description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, required=True)
    parser.add_argument("--world", default="obs1")
    parser.add_argument("--timeout", type=float, default=30.0, help="wall s for each service call")
    args = parser.parse_args(argv)
    driver = Driver(args.robots, args.world, args.timeout)
    try:
        for line in sys.stdin:
            if not line.strip():
                continue
            try:
                if not driver.handle(json.loads(line)):
                    break
            except (RuntimeError, TimeoutError, ValueError, KeyError) as error:
                emit("error", message=f"{type(error).__name__}: {error}")
    finally:
        driver.client.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
