"""Supervised child processes: restarted with back-off when they exit, never outliving ``flock``.

Like launch's ``respawn``: a process that exits on its own is started again after a delay that
doubles from ``RestartPolicy.first_delay`` to ``max_delay`` (back to the first after ``reset_after`` s
of uptime), with one line on stderr per restart. A process that keeps failing at start-up (it exits
with a status > 0 within ``quick_s`` of its start ``max_quick_failures`` times in a row, e.g. status 2
for a bad configuration) is given up and reported. Every child runs in a session of its own and gets
SIGTERM from the kernel if ``flock`` dies (``PR_SET_PDEATHSIG``), so none outlives it even on SIGKILL.
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


@dataclass(frozen=True)
class RestartPolicy:
    """When to restart a process that exited and when to give up on it."""

    first_delay: float = 0.5  # s before the first restart
    max_delay: float = 10.0  # s, the back-off's cap
    reset_after: float = 30.0  # s of uptime after which the delay is back to first_delay
    quick_s: float = 5.0  # an exit with status > 0 this soon after the start is a start-up failure
    max_quick_failures: int = 3  # start-up failures in a row before giving up


def _die_with_parent() -> None:
    """Pre-exec hook: SIGTERM this child when the thread that started it ends (flock exits or is killed)."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)


@dataclass
class Child:
    """One supervised process: its command, environment, log file and restart bookkeeping."""

    name: str
    command: list[str]
    env: dict[str, str]
    log_path: str = ""
    proc: subprocess.Popen | None = None
    started_at: float = 0.0
    restarts: int = 0
    delay: float = 0.0
    quick_failures: int = 0
    restart_at: float | None = None
    min_delay: float = 0.0
    respawn: bool = True
    given_up: bool = False
    log: IO[str] | None = field(default=None, repr=False)

    def spawn(self) -> None:
        """Start (or start again) the process; its output goes to ``log_path`` (new, then appended) or is inherited."""
        if self.log_path and self.log is None:
            Path(self.log_path).parent.mkdir(parents=True, exist_ok=True)
            self.log = open(self.log_path, "a" if self.restarts else "w", encoding="utf-8")
        if self.log is not None and self.restarts:
            self.log.write(f"--- flock: restart {self.restarts} of {self.name} ---\n")
            self.log.flush()
        self.proc = subprocess.Popen(self.command, stdin=subprocess.DEVNULL, stdout=self.log,
                                     stderr=subprocess.STDOUT if self.log else None, env=self.env,
                                     start_new_session=True, preexec_fn=_die_with_parent)
        self.started_at = time.monotonic()
        self.restart_at = None

    def running(self) -> bool:
        """Whether the process is alive now."""
        return self.proc is not None and self.proc.poll() is None

    def signal(self, signum: int) -> None:
        """Send ``signum`` to the process's whole session (its group); no error if it is gone."""
        if self.proc is not None and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signum)
            except ProcessLookupError:
                pass


class Supervisor:
    """A set of named child processes kept running by a background thread until ``stop``."""

    def __init__(self, policy: RestartPolicy | None = None, period: float = 0.1, program: str = "flock") -> None:
        self.policy = policy or RestartPolicy()
        self.children: dict[str, Child] = {}
        self._period = period
        self._program = program
        self._lock = threading.RLock()
        self._stopping = threading.Event()  # no more restarts
        self._done = threading.Event()  # the thread may end (its children got PR_SET_PDEATHSIG: only when stopped)
        self._thread: threading.Thread | None = None

    def add(self, name: str, command: list[str], env: dict[str, str], log_path: str = "",
            min_delay: float = 0.0) -> None:
        """Start the process ``name`` now and supervise it from then on (restarts no sooner than ``min_delay`` s)."""
        child = Child(name, list(command), dict(env), log_path, min_delay=min_delay)
        child.delay = self._first_delay(child)
        with self._lock:
            self.children[name] = child
            child.spawn()
        if self._thread is None:
            self._thread = threading.Thread(target=self._watch, name="flock-supervisor", daemon=True)
            self._thread.start()

    def _first_delay(self, child: Child) -> float:
        """Return the first restart delay of ``child``."""
        return max(self.policy.first_delay, child.min_delay)

    def _say(self, text: str) -> None:
        """One log line on stderr."""
        print(f"{self._program}: {text}", file=sys.stderr, flush=True)

    def _watch(self) -> None:
        """Run the supervision thread: poll every ``period`` s until ``stop``."""
        while not self._done.wait(self._period):
            if self._stopping.is_set():
                continue
            with self._lock:
                for child in self.children.values():
                    self._check(child, time.monotonic())

    def _check(self, child: Child, now: float) -> None:
        """Schedule a restart of ``child`` if it exited, or restart it if its delay is over."""
        if child.given_up or child.proc is None or self._stopping.is_set():
            return
        if child.restart_at is not None:
            if now >= child.restart_at:
                child.restarts += 1
                child.spawn()
            return
        status = child.proc.poll()
        if status is None or not child.respawn:
            return
        uptime = now - child.started_at
        if uptime >= self.policy.reset_after:
            child.delay, child.quick_failures = self._first_delay(child), 0
        child.quick_failures = child.quick_failures + 1 if status > 0 and uptime < self.policy.quick_s else 0
        if child.quick_failures >= self.policy.max_quick_failures:
            child.given_up = True
            where = f" (see {child.log_path})" if child.log_path else ""
            self._say(f"{child.name} exited with status {status} {child.quick_failures} times in a row within "
                      f"{self.policy.quick_s:g} s of its start; not restarting it{where}")
            return
        child.restart_at = now + child.delay
        self._say(f"{child.name} exited with status {status}; restarting in {child.delay:g} s "
                  f"(restart {child.restarts + 1})")
        child.delay = max(min(child.delay * 2, self.policy.max_delay), child.min_delay)

    def kill(self, name: str, restart: bool = True) -> None:
        """SIGKILL the process ``name`` now; supervision restarts it unless ``restart`` is False."""
        with self._lock:
            child = self.children[name]
            child.respawn = restart
            if child.proc is not None and child.proc.poll() is None:
                child.signal(signal.SIGKILL)
                child.proc.wait(timeout=10)

    def resume(self, name: str) -> None:
        """Supervise ``name`` again (after ``kill(name, restart=False)``), starting it now if it is not running."""
        with self._lock:
            child = self.children[name]
            child.respawn, child.given_up, child.quick_failures = True, False, 0
            child.delay = self._first_delay(child)
            if not child.running():
                child.restarts += 1
                child.spawn()

    def failed(self) -> list[str]:
        """Names of the processes not running now (exited and awaiting a restart, given up, or killed for good)."""
        with self._lock:
            return [name for name, child in self.children.items() if not child.running()]

    def given_up(self) -> list[str]:
        """Names of the processes that kept failing at start-up and are no longer restarted."""
        with self._lock:
            return [name for name, child in self.children.items() if child.given_up]

    def stop(self, timeout: float = 10.0) -> None:
        """Stop supervising, SIGINT every process (last started first), SIGKILL what is left after ``timeout`` s.

        The supervision thread ends only after its children did: its end would send them SIGTERM on top.
        """
        self._stopping.set()
        try:
            self._stop_children(timeout)
        finally:
            self._done.set()
            if self._thread is not None and self._thread is not threading.current_thread():
                self._thread.join(timeout=5.0)

    def _stop_children(self, timeout: float) -> None:
        """SIGINT every process, last started first; SIGKILL what is left after ``timeout`` s; close the logs."""
        with self._lock:
            children = list(reversed(self.children.values()))
            for child in children:
                child.signal(signal.SIGINT)
            deadline = time.monotonic() + timeout
            for child in children:
                if child.proc is None:
                    continue
                try:
                    child.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    child.signal(signal.SIGKILL)
                    child.proc.wait(timeout=10)
                if child.log is not None:
                    child.log.close()
                    child.log = None
