"""Moorebot Scouts over real ROS 1: ``flock robot --base scout`` drives Debian's rosmaster and the Scout emulator.

In one ``Lan(robots=2)``: each robot host runs Debian's rosmaster (port 11311 at its address) and the Scout
motor emulator (``swarm_sim/scout_emulator.py``, the firmware's axes, deadman and ToF limiter, here with an
obstacle 5 cm ahead); the workstation namespace runs ``flock robot --id K --base scout --ros1-master
http://<robot>:11311`` for both (robot 0 on ``cmd_vel``, robot 1 on ``cmd_vel_force``) and a sensing feeder
(``flock_testbeds.lan.feeder``). Everything is awaited on the emulators' and the feeder's timestamped events
(``time.monotonic()``, one clock for every namespace). Needs root, ``ip netns`` and Debian's ROS 1 (skipped
with the reason otherwise; ``bash scripts/setup.sh`` as root installs it).

The floor link ``scout_floor`` (ROS 2 only) is tested in-process: the emulators' datagrams become Twists for
the simulator and are answered with the front range from the poses and the world; bad datagrams are refused.
"""
from __future__ import annotations

import json
import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import pytest

from flock_testbeds.lan.netns import WS, Lan, robot_host, unavailable
from flock_testbeds.lan.scout import Emulator, master_uri, ros1_unavailable, start_emulator, start_master

SKIP = unavailable() or ros1_unavailable()
needs_ros1_lan = pytest.mark.skipif(bool(SKIP), reason=SKIP or "runs")

MAX_SENSING_AGE = 0.45  # s (the feeder senses at 5 Hz)
STOP_WITHIN = 0.5  # s: the bound on every stop
DEADMAN = 1.2  # s: the firmware's 600 ms window stops the motors 0.6 to 1.2 s after the last command
TICK = 0.1  # s: the bridge's keep-alive period (scout_rate 10 Hz)
TOPICS = {0: "cmd_vel", 1: "cmd_vel_force"}


def expected_command() -> tuple[float, float]:
    """Return the LD law's (forward m/s, yaw rad/s) for the feeder's sensing, from the core controller."""
    from flocking_core.ld.actuation import wheels_to_twist
    from flocking_core.ld.controller import RobotController
    from flocking_core.ld.params import LDParams
    from flocking_core.ld.robot import load_robot

    robot = load_robot("moorebot_scout")
    bearings = np.array([0.5, 0.8])
    left, right = RobotController(robot).command(LDParams.default().as_array(), np.array([1.0, 1.5]), np.cos(bearings),
                                                 np.sin(bearings), math.cos(1.0), math.sin(1.0), np.full(4, 0.8),
                                                 (0.0, 0.0, 0.0))
    forward, yaw = wheels_to_twist(left, right, robot.wheel_base)
    return float(forward), float(yaw)


class Events:
    """JSON events of a process's stdout, read by a thread; ``wait`` returns the first that matches."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc, self.items, self.queue = proc, [], queue.Queue()  # type: ignore[var-annotated]
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                self.queue.put(json.loads(line))
            except json.JSONDecodeError:
                continue
        self.queue.put(None)

    def wait(self, match: Callable[[dict[str, Any]], bool], timeout: float, what: str) -> dict[str, Any]:
        """Return the next event ``match`` accepts (earlier ones are kept in ``items``)."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                item = self.queue.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                item = {}
            assert item is not None, f"the process exited (status {self.proc.poll()}) before {what}"
            if item:
                self.items.append(item)
                if match(item):
                    return item
            assert time.monotonic() < deadline, f"timed out after {timeout} s waiting for {what}"


def send(proc: subprocess.Popen, **request: Any) -> None:
    """Write one JSON request to the feeder."""
    assert proc.stdin is not None
    proc.stdin.write(json.dumps(request) + "\n")
    proc.stdin.flush()


def cmd(emulator: Emulator, after: float, moving: bool, timeout: float, what: str) -> dict[str, Any]:
    """Return the first command the emulator received after ``after`` that is non-zero (``moving``) or zero."""
    return emulator.wait(lambda e: e["event"] == "cmd" and (e["y"] != 0.0 or e["z"] != 0.0) == moving, timeout,
                         after=after, what=what)


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (from /proc)."""
    parents: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(entry.name))
    found, todo = [], [pid]
    while todo:
        children = parents.get(todo.pop(), [])
        found += children
        todo += children
    return found


def bridge_of(robot: subprocess.Popen) -> int:
    """Return the pid of the Scout bridge started by a ``flock robot`` process."""
    for pid in descendants(robot.pid):
        try:
            if b"scout_bridge.py" in Path(f"/proc/{pid}/cmdline").read_bytes():
                return pid
        except OSError:
            continue
    raise AssertionError("no scout_bridge.py process below the flock robot process")


@pytest.fixture
def scouts(tmp_path: Path, ros_env_factory: Any) -> Iterator[dict[str, Any]]:
    """Build the LAN with two emulated Scouts (robot 1's link cut), the robots' LD nodes and the feeder."""
    with ros_env_factory(23), Lan(robots=2) as lan:
        emulators = {}
        for k in (0, 1):
            start_master(lan, robot_host(k), tmp_path)
            emulators[k] = start_emulator(lan, robot_host(k), k, tmp_path, "--tof", "0.05")
        lan.cut(robot_host(1))  # robot 1 out of radio range when its LD node starts
        robots, logs = {}, {}
        for k in (0, 1):
            logs[k] = tmp_path / f"robot{k}.log"
            with open(logs[k], "wb") as log:
                robots[k] = lan.run(WS, [sys.executable, "-m", "flock_cli", "robot", "--id", str(k), "--robot-model",
                                         "moorebot_scout", "--base", "scout", "--ros1-master",
                                         master_uri(lan.ip(robot_host(k))), "--scout-topic", TOPICS[k],
                                         "--max-sensing-age", str(MAX_SENSING_AGE)], stdout=log, stderr=log)
        feeder = lan.run(WS, [sys.executable, "-m", "flock_testbeds.lan.feeder", "--robots", "0,1", "--rate", "5"],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=open(tmp_path / "feeder.log", "wb"),
                         text=True, bufsize=1)
        yield {"lan": lan, "emulators": emulators, "robots": robots, "logs": logs, "feeder": feeder,
               "events": Events(feeder)}


def check_axes_and_keep_alive(rig: dict[str, Any], forward: float, yaw: float) -> None:
    """Robot 0 (cmd_vel): forward on linear.y only, +yaw on angular.z, re-sent >= 5 Hz; the ToF limiter cuts it."""
    emulator = rig["emulators"][0]
    first = cmd(emulator, -1.0, True, 90.0, "robot 0's first non-zero command")
    assert first["topic"] == "/cmd_vel" and first["x"] == 0.0, first
    assert first["y"] == pytest.approx(forward, abs=1e-9) and first["z"] == pytest.approx(yaw, abs=1e-9), first
    assert forward > 0.0 and yaw > 0.0  # the feeder's goal and neighbours lie to the left: counter-clockwise
    motor = emulator.wait(lambda e: e["event"] == "motor" and e["yaw"] != 0.0, 5.0, after=first["t"] - 1e-6,
                          what="robot 0's motors")
    assert motor["why"] == "tof" and motor["forward"] == 0.0 and motor["lateral"] == 0.0, motor  # 5 cm ahead
    end = emulator.wait(lambda e: e["event"] == "cmd", 10.0, after=first["t"] + 2.0, what="2 s of commands")
    window = [e for e in emulator.since(first["t"] - 1e-6, "cmd") if e["t"] <= end["t"]]
    rate = (len(window) - 1) / (end["t"] - first["t"])
    gaps = np.diff([e["t"] for e in window])
    print(f"\nrobot 0 keep-alive: {rate:.1f} Hz over {end['t'] - first['t']:.2f} s (feeder 5 Hz), "
          f"largest gap {gaps.max():.3f} s")
    assert rate >= 5.0 and gaps.max() < 0.6, (rate, gaps.max())
    assert all(e["x"] == 0.0 and e["topic"] == "/cmd_vel" for e in window)


def check_unreachable_then_reached(rig: dict[str, Any], forward: float) -> None:
    """Robot 1 started out of reach: one clear line, never driven; once restored it drives (cmd_vel_force)."""
    events, emulator, lan = rig["events"], rig["emulators"][1], rig["lan"]
    state = events.wait(lambda e: e["event"] == "status" and e["robot"] == 1 and
                        e["base_state"].startswith("master unreachable"), 30.0, "robot 1 unreachable")
    uri = master_uri(lan.ip(robot_host(1)))
    assert uri in state["base_state"], state
    cut_seen = time.monotonic()
    lines = [line for line in rig["logs"][1].read_text().splitlines() if "scout_bridge robot 1" in line]
    unreachable = [line for line in lines if "unreachable" in line]
    assert len(unreachable) == 1 and uri in unreachable[0] and "timed out" in unreachable[0], lines
    print(f"robot 1, link cut: {unreachable[0].strip()}")
    assert emulator.since(-1.0, "cmd") == []  # never driven
    lan.restore(robot_host(1))
    first = cmd(emulator, cut_seen, True, 30.0, "robot 1 driven after the link came back")
    assert first["topic"] == "/cmd_vel_force" and first["y"] == pytest.approx(forward, abs=1e-9), first
    motor = emulator.wait(lambda e: e["event"] == "motor" and e["forward"] != 0.0, 5.0, after=first["t"] - 1e-6,
                          what="robot 1's motors")
    assert motor["why"] == "command" and motor["forward"] == pytest.approx(forward), motor  # no ToF limiter
    both = cmd(rig["emulators"][0], first["t"], True, 2.0, "robot 0 still driven")
    assert both["t"] - first["t"] < 0.5  # both robots driven at once from one workstation


def check_stale_stop(rig: dict[str, Any]) -> None:
    """Robot 0's sensing stops: zero at the Scout within 0.5 s of the sensing going stale; then it resumes."""
    feeder, events, emulator = rig["feeder"], rig["events"], rig["emulators"][0]
    send(feeder, op="sense", robot=0, on=False)
    last = events.wait(lambda e: e["event"] == "sense" and e["robot"] == 0, 5.0, "the feeder's ack")["last"]
    zero = cmd(emulator, last, False, 5.0, "robot 0's zero after stale sensing")
    latency = zero["t"] - (last + MAX_SENSING_AGE)
    print(f"stale stop: zero at the Scout {zero['t'] - last:.3f} s after the last sensing, {latency:.3f} s after "
          f"it went stale (max_sensing_age {MAX_SENSING_AGE} s)")
    assert latency <= STOP_WITHIN
    send(feeder, op="sense", robot=0, on=True)
    cmd(emulator, zero["t"], True, 10.0, "robot 0 driven again on fresh sensing")


def check_deadman(rig: dict[str, Any]) -> None:
    """SIGKILL robot 0's bridge: the Scout's own deadman zeroes its motors; the LD node restarts the bridge."""
    emulator = rig["emulators"][0]
    pid = bridge_of(rig["robots"][0])
    ps = subprocess.run(["ps", "-o", "rss=,pcpu=,cputime=,etime=", "-p", f"{pid},{bridge_of(rig['robots'][1])}"],
                        capture_output=True, text=True).stdout.splitlines()
    print(f"bridges (RSS KiB, %CPU, CPU time, elapsed): {[line.split() for line in ps]}")
    os.kill(pid, signal.SIGKILL)
    killed = time.monotonic()
    stop = emulator.wait(lambda e: e["event"] == "motor" and e["why"] == "deadman", DEADMAN + 2.0, after=killed,
                         what="the deadman stop")
    last = max(e["t"] for e in emulator.since(-1.0, "cmd") if e["t"] < stop["t"])
    print(f"deadman: motors zero {stop['t'] - last:.3f} s after the last command ({stop['t'] - killed:.3f} s after "
          f"the SIGKILL)")
    assert last <= killed + 0.05 and stop["t"] - last <= DEADMAN + TICK, (last, killed, stop)
    cmd(emulator, stop["t"], True, 30.0, "robot 0 driven by its restarted bridge")


def check_failure_and_sigterm(rig: dict[str, Any]) -> None:
    """Send a failure event for robot 1 and SIGTERM to robot 0's LD node: zero at each Scout within 0.5 s."""
    feeder, events, emulators, robots = rig["feeder"], rig["events"], rig["emulators"], rig["robots"]
    send(feeder, op="fail", robot=1)
    sent = events.wait(lambda e: e["event"] == "fail", 5.0, "the feeder's fail ack")["sent"]
    zero = cmd(emulators[1], sent, False, 5.0, "robot 1's zero after its failure")
    print(f"failure stop: zero at the Scout {zero['t'] - sent:.3f} s after the failure event")
    assert zero["t"] - sent <= STOP_WITHIN
    os.kill(robots[0].pid, signal.SIGTERM)  # ip netns exec and the shim exec: this is the LD node's process
    told = time.monotonic()
    zero = cmd(emulators[0], told, False, 5.0, "robot 0's zero after SIGTERM")
    print(f"SIGTERM stop: zero at the Scout {zero['t'] - told:.3f} s after the signal")
    assert zero["t"] - told <= STOP_WITHIN
    assert robots[0].wait(timeout=20) == 0


@needs_ros1_lan
def test_scouts_driven_by_flock_robot_over_ros1(scouts: dict[str, Any]) -> None:
    """Axes, keep-alive, an unreachable master, cmd_vel_force, stale / deadman / failure / SIGTERM stops."""
    forward, yaw = expected_command()
    scouts["events"].wait(lambda e: e["event"] == "ready", 120.0, "both LD nodes subscribing the feeder")
    check_axes_and_keep_alive(scouts, forward, yaw)
    check_unreachable_then_reached(scouts, forward)
    check_stale_stop(scouts)
    check_deadman(scouts)
    check_failure_and_sigterm(scouts)
    send(scouts["feeder"], op="quit")



@pytest.fixture
def floor(ros_env_factory: Any) -> Iterator[dict[str, Any]]:
    """Make a ScoutFloor node (2 robots, obs1) on a free UDP port, a driver node, an executor and a UDP socket."""
    import socket

    import rclpy
    from geometry_msgs.msg import PoseArray, Twist
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from flocking_ros.adapter import RELIABLE
    from swarm_sim.scout_floor import ScoutFloor

    with ros_env_factory(24):
        context = Context()
        rclpy.init(context=context)
        udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        udp.bind(("127.0.0.1", 0))
        udp.settimeout(0.1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]  # a free port for the floor
        node = ScoutFloor(context=context, parameter_overrides=[
            Parameter("robots", value=2), Parameter("listen", value=f"127.0.0.1:{port}"),
            Parameter("world", value="obs1")])
        driver = rclpy.create_node("floor_driver", context=context)
        twists: list[Any] = []
        driver.create_subscription(Twist, "/robot_1/cmd_vel", twists.append, 10)
        executor = SingleThreadedExecutor(context=context)
        for each in (node, driver):
            executor.add_node(each)
        try:
            yield {"node": node, "udp": udp, "address": ("127.0.0.1", port), "executor": executor, "twists": twists,
                   "poses": driver.create_publisher(PoseArray, "/sim/poses", RELIABLE)}
        finally:
            udp.close()
            for each in (node, driver):
                each.destroy_node()
            rclpy.try_shutdown(context=context)


def test_floor_link_publishes_motion_and_answers_front_range(floor: dict[str, Any]) -> None:
    """scout_floor: SCV1 motion -> /robot_K/cmd_vel Twist; TOF1 front range from /sim/poses; bad ones refused."""
    import socket
    import struct

    from geometry_msgs.msg import PoseArray

    from flocking_ros.adapter import fill_pose_array
    from swarm_sim.scout_floor import SCV, TOF

    udp, address, executor, twists = floor["udp"], floor["address"], floor["executor"], floor["twists"]
    poses = PoseArray()
    fill_pose_array(poses, np.array([[0.15, 1.0, math.pi], [1.0, 1.0, math.pi]]), time.time_ns())
    replies: dict[int, float] = {}
    deadline = time.monotonic() + 30.0
    while (len(replies) < 2 or not twists) and time.monotonic() < deadline:
        floor["poses"].publish(poses)
        executor.spin_once(timeout_sec=0.05)
        for k in (0, 1):
            udp.sendto(SCV.pack(b"SCV1", k, 0.2, -0.05, 0.5), address)
            try:
                _, robot, front = TOF.unpack(udp.recv(64))
                replies[robot] = front
            except (socket.timeout, struct.error):
                pass
    # robot 0 faces the wall x = 0 from 0.15 m (rim 0.07 m); robot 1 faces robot 0's disc (rim 0.69 m)
    assert replies.get(0) == pytest.approx(0.07) and replies.get(1) == pytest.approx(0.69), replies
    assert twists and (twists[0].linear.x, twists[0].linear.y, twists[0].angular.z) == (0.2, -0.05, 0.5)
    for bad in (b"junk", SCV.pack(b"SCV1", 7, 0.1, 0.0, 0.0), SCV.pack(b"SCV1", 0, math.nan, 0.0, 0.0)):
        udp.sendto(bad, address)
    deadline, answered = time.monotonic() + 10.0, False
    while not (answered and floor["node"].refused >= 3) and time.monotonic() < deadline:  # still answering
        udp.sendto(SCV.pack(b"SCV1", 0, 0.0, 0.0, 0.0), address)
        try:
            answered = answered or TOF.unpack(udp.recv(64))[1] == 0
        except socket.timeout:
            pass
    assert answered and floor["node"].refused == 3, floor["node"].refused
