"""Emulated Moorebot Scouts in a ``Lan``: Debian's ROS 1 master and the Scout motor emulator in a robot's namespace.

    with Lan(robots=2) as lan:
        master = start_master(lan, "r0", log_dir)             # rosmaster --core -p 11311 at r0's address
        emulator = start_emulator(lan, "r0", 0, log_dir, "--tof", "0.05")
        emulator.wait(lambda e: e["event"] == "motor", 5.0)   # its JSON events (see swarm_sim/scout_emulator.py)

ROS 1 runs under Debian's ``/usr/bin/python3`` (rospy, rosmaster), never the .venv: ``ros1_env`` gives a
process the master URI and ROS_IP and drops the workspace's Python and ROS 2 variables. Every wait is
bounded and raises ``Ros1Error`` with the process's log tail.
"""
from __future__ import annotations

import json
import subprocess
import threading
import time
from pathlib import Path
from typing import Any, Callable

from flock_testbeds.lan.netns import Lan
from ld_flocking import scout_bridge
from swarm_sim import scout_emulator

ROS1_PYTHON = "/usr/bin/python3"
ROSMASTER = "/usr/bin/rosmaster"
ROS1_PORT = 11311
DROPPED = ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "AMENT_PREFIX_PATH", "LD_LIBRARY_PATH", "ROS_HOSTNAME",
           "ROS_NAMESPACE", "ROS_DISTRO", "ROS_VERSION", "ROS_PYTHON_VERSION")
INSTALL_HINT = ("as root, bash scripts/setup.sh installs Debian's python3-rospy python3-rosmaster "
                "python3-geometry-msgs python3-nav-msgs ros-core")
WAIT_MASTER = """import sys, time, xmlrpc.client
uri, deadline = sys.argv[1], time.monotonic() + float(sys.argv[2])
while True:
    try:
        sys.exit(0 if xmlrpc.client.ServerProxy(uri).getPid("/ld_wait")[0] == 1 else 1)
    except Exception as error:
        if time.monotonic() > deadline:
            sys.exit(f"{uri}: {error}")
        time.sleep(0.05)
"""


class Ros1Error(RuntimeError):
    """A ROS 1 process did not start, or an awaited event did not come in time."""


def ros1_files() -> dict[str, Path]:
    """Return the files run under ROS 1: ``bridge`` (ld_flocking/scout_bridge.py), ``emulator`` (swarm_sim's)."""
    return {"bridge": Path(scout_bridge.__file__).resolve(), "emulator": Path(scout_emulator.__file__).resolve()}


def ros1_env(master: str, ros_ip: str, home: Path) -> dict[str, str | None]:
    """Return the environment changes (for ``Lan.run``) of a ROS 1 process: master, ROS_IP, logs under ``home``."""
    env: dict[str, str | None] = {key: None for key in DROPPED}
    env.update(ROS_MASTER_URI=master, ROS_IP=ros_ip, ROS_HOME=str(home), ROS_LOG_DIR=str(home / "log"))
    return env


def master_uri(ip: str, port: int = ROS1_PORT) -> str:
    """Return the URI of a ROS 1 master at ``ip``:``port``."""
    return f"http://{ip}:{port}"


def ros1_unavailable(python: str = ROS1_PYTHON) -> str:
    """Why ROS 1 cannot run here ('' when it can): Debian's python3 with rospy and rosmaster is needed."""
    if not Path(python).is_file():
        return f"no {python} (Debian's python3; {INSTALL_HINT})"
    if not Path(ROSMASTER).is_file():
        return f"no {ROSMASTER} ({INSTALL_HINT})"
    env = {"PATH": "/usr/bin:/bin", "HOME": "/tmp"}
    try:
        probe = subprocess.run([python, "-c", "import rospy, rosgraph, geometry_msgs.msg"], capture_output=True,
                               text=True, env=env, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as error:
        return f"{python} cannot run: {error}"
    if probe.returncode != 0:
        lines = probe.stderr.strip().splitlines() or [f"exit status {probe.returncode}"]
        return f"{python} cannot import rospy ({lines[-1]}; {INSTALL_HINT})"
    return ""


def log_tail(path: Path, lines: int = 8) -> str:
    """Return the last ``lines`` lines of a log file ('' if there is none)."""
    try:
        return " | ".join(path.read_text(errors="replace").strip().splitlines()[-lines:])
    except OSError:
        return ""


def start_master(lan: Lan, host: str, log_dir: Path, port: int = ROS1_PORT, timeout: float = 30.0) -> subprocess.Popen:
    """Start ``rosmaster --core -p port`` in ``host``'s namespace; return it once it answers (``timeout`` s)."""
    ip = lan.ip(host)
    uri = master_uri(ip, port)
    home = log_dir / f"ros1-{host}"
    home.mkdir(parents=True, exist_ok=True)
    log = home / "rosmaster.log"
    with open(log, "ab") as out:
        proc = lan.run(host, [ROS1_PYTHON, ROSMASTER, "--core", "-p", str(port)], ros1_env(uri, ip, home),
                       stdout=out, stderr=subprocess.STDOUT)
    waiter = lan.run(host, [ROS1_PYTHON, "-c", WAIT_MASTER, uri, str(timeout)], ros1_env(uri, ip, home),
                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _, err = waiter.communicate(timeout=timeout + 15.0)
    except subprocess.TimeoutExpired:
        waiter.kill()
        err = "no answer"
    if waiter.returncode != 0 or proc.poll() is not None:
        raise Ros1Error(f"the ROS 1 master {uri} in {host} did not answer within {timeout:.0f} s "
                        f"({(err or '').strip()}); its log: {log_tail(log)}")
    return proc


class Emulator:
    """A Scout motor emulator process in a robot's namespace and the JSON events it printed (``t``: monotonic s)."""

    def __init__(self, proc: subprocess.Popen, log: Path) -> None:
        self.proc, self.log = proc, log
        self.events: list[dict[str, Any]] = []
        self.ended = False  # its stdout closed (the process exited)
        self.changed = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                event = json.loads(line)
            except json.JSONDecodeError:
                continue
            with self.changed:
                self.events.append(event)
                self.changed.notify_all()
        with self.changed:
            self.ended = True
            self.changed.notify_all()

    def wait(self, match: Callable[[dict[str, Any]], bool], timeout: float, after: float = -1.0,
             what: str = "an event") -> dict[str, Any]:
        """Return the first event with ``t`` > ``after`` that ``match`` accepts; Ros1Error after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        with self.changed:
            while True:
                found = next((e for e in self.events if e["t"] > after and match(e)), None)
                if found is not None:
                    return found
                left = deadline - time.monotonic()
                if left <= 0 or self.ended:
                    raise Ros1Error(f"the Scout emulator gave no {what} within {timeout:g} s"
                                    f"{' (it exited)' if self.ended else ''}; stderr: {log_tail(self.log)}")
                self.changed.wait(min(left, 0.5))

    def since(self, after: float, event: str) -> list[dict[str, Any]]:
        """Return the events named ``event`` with ``t`` > ``after``."""
        with self.changed:
            return [e for e in self.events if e["t"] > after and e["event"] == event]


def start_emulator(lan: Lan, host: str, robot: int, log_dir: Path, *options: str, port: int = ROS1_PORT,
                   timeout: float = 30.0) -> Emulator:
    """Start the Scout emulator for ``robot`` in ``host``'s namespace (its master there); wait for it to subscribe."""
    ip = lan.ip(host)
    home = log_dir / f"ros1-{host}"
    home.mkdir(parents=True, exist_ok=True)
    log = home / f"emulator-{robot}.err"
    with open(log, "ab") as err:
        proc = lan.run(host, [ROS1_PYTHON, str(ros1_files()["emulator"]), "--robot", str(robot), *options],
                       ros1_env(master_uri(ip, port), ip, home), stdout=subprocess.PIPE, stderr=err, text=True,
                       bufsize=1)
    emulator = Emulator(proc, log)
    emulator.wait(lambda e: e["event"] == "ready", timeout, what="ready event")
    return emulator
