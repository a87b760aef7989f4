"""Talk to ``flock_testbeds.lan.driver`` running in the workstation's namespace: requests in, events out."""
from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time
from typing import Any, Callable

from flock_testbeds.lan.graph import LanGraph
from flock_testbeds.lan.netns import WS


class DriverError(RuntimeError):
    """The driver reported an error, exited, or an awaited event did not come in time."""


class DriverProcess:
    """The driver process (``python -m flock_testbeds.lan.driver``) and a thread that reads its events."""

    def __init__(self, graph: LanGraph, call_timeout: float = 30.0) -> None:
        self.graph = graph
        argv = [sys.executable, "-m", "flock_testbeds.lan.driver", "--robots", str(graph.config.robots),
                "--world", graph.config.world, "--timeout", str(call_timeout)]
        self._log = open(graph.log_dir / "driver.log", "a", encoding="utf-8")
        self.proc = graph.lan.run(WS, argv, graph.workstation_env(), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  stderr=self._log, text=True, bufsize=1)
        self.events: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self.history: list[dict[str, Any]] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                self.events.put(json.loads(line))
            except json.JSONDecodeError:
                continue
        self.events.put(None)

    def send(self, **request: Any) -> None:
        """Send one request."""
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(json.dumps(request) + "\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError) as error:
            raise DriverError(f"the driver is gone ({error}); log: {self.graph.log_dir / 'driver.log'}") from None

    def wait(self, event: str, timeout: float, where: Callable[[dict[str, Any]], bool] | None = None) -> dict[str, Any]:
        """Return the next event named ``event`` (matching ``where``); raise DriverError on an error or timeout."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise DriverError(f"no '{event}' event from the driver within {timeout:.0f} s")
            try:
                item = self.events.get(timeout=left)
            except queue.Empty:
                continue
            if item is None:
                raise DriverError(f"the driver exited (status {self.proc.wait()}); "
                                  f"log: {self.graph.log_dir / 'driver.log'}")
            self.history.append(item)
            if item["event"] == "error":
                raise DriverError(item["message"])
            if item["event"] == event and (where is None or where(item)):
                return item

    def ready(self, robots: int | None = None, timeout: float = 90.0) -> dict[str, Any]:
        """Wait until the graph is complete (``robots`` LD nodes, default all)."""
        self.send(op="ready", robots=robots, timeout=timeout)
        return self.wait("ready", timeout + 10.0)

    def trial(self, seed: int, theta: float = 0.0, watch: int = -1, wall_timeout: float = 600.0,
              **extra: Any) -> dict[str, Any]:
        """Run one trial and return its "trial" event."""
        self.send(op="trial", seed=seed, theta=theta, watch=watch, **extra)
        return self.wait("trial", wall_timeout)

    def close(self) -> None:
        """Ask the driver to quit; kill it if it does not within 10 s."""
        try:
            self.send(op="quit")
            if self.proc.stdin is not None:
                self.proc.stdin.close()
        except (DriverError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)
        self._log.close()

    def __enter__(self) -> DriverProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def sensing_fractions(trial: dict[str, Any], robots: int) -> list[float | None]:
    """Per robot, the fraction of sensing cycles its LD node received in a trial (None: no status came)."""
    out: list[float | None] = []
    for k in range(robots):
        entry = trial["status"].get(str(k))
        total = entry[0] + entry[1] if entry else 0
        out.append(entry[0] / total if total else None)
    return out
