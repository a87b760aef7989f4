"""Stale Fast DDS shared-memory files removed, live ones never (flocking_ros.shm, flock shm-clean).

- in a folder of made-up files: names whose lock files nobody holds are removed with all their files
  (segment, locks, port semaphore); names locked (exclusively or shared) by a living holder, too new
  to judge, or segments without a lock file are left; an orphaned port (no lock file, old) is removed
  unless a process maps it or it is new;
- with real nodes: a node process SIGKILLed leaves its segment and ports; the cleaner removes them (a
  port may instead be taken over by the next participant, of any session, that gets its number), while
  a living node process's files stay (same inodes, still locked) and it still answers a node started
  after the cleaning, over the same domain.
DDS traffic stays on this host (ros_env_factory); every wait is bounded.
"""
from __future__ import annotations

import fcntl
import mmap
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Iterator

import pytest

ECHO = r"""
import rclpy
from rclpy.node import Node
from std_msgs.msg import String

rclpy.init()
node = Node("shm_echo")
pong = node.create_publisher(String, "/shm_pong", 10)
node.create_subscription(String, "/shm_ping", lambda msg: pong.publish(String(data="pong " + msg.data)), 10)
print("ready", flush=True)
rclpy.spin(node)
"""


def _make(folder: Path, name: str, age: float, kinds: tuple[str, ...] = ("_el",), sem: bool = False) -> None:
    """Write the files of a made-up name ``age`` s old."""
    files = [name, *(name + k for k in kinds)] + ([f"sem.{name}_mutex"] if sem else [])
    for file in files:
        (folder / file).write_bytes(b"")
        when = time.time() - age
        os.utime(folder / file, (when, when))


def test_made_up_names(tmp_path: Path) -> None:
    from flocking_ros.shm import clean_stale_shm, orphan_ports, shm_names, stale_names

    _make(tmp_path, "fastrtps_0123456789abcdef", 60)  # stale segment
    _make(tmp_path, "fastrtps_port7011", 60, ("_sl",), sem=True)  # stale shared port
    _make(tmp_path, "fastdds_fedcba9876543210", 60)  # stale segment, Fast DDS 3 naming
    _make(tmp_path, "fastrtps_aaaaaaaaaaaaaaaa", 60)  # live: locked exclusively below
    _make(tmp_path, "fastrtps_port7013", 60, ("_sl",), sem=True)  # live: locked shared below
    _make(tmp_path, "fastrtps_bbbbbbbbbbbbbbbb", 0.0)  # too new to judge
    _make(tmp_path, "fastrtps_cccccccccccccccc", 60, ())  # a segment without a lock file: never touched
    _make(tmp_path, "fastrtps_port7021", 60, (), sem=True)  # orphaned port (no lock file), nobody maps it
    _make(tmp_path, "fastrtps_port7023", 60, (), sem=True)  # orphaned port mapped below: in use
    _make(tmp_path, "fastrtps_port7025", 5, (), sem=True)  # orphaned port, too new
    (tmp_path / "unrelated_file").write_bytes(b"")
    (tmp_path / "fastrtps_port7023").write_bytes(b"\0" * 4096)
    os.utime(tmp_path / "fastrtps_port7023", (time.time() - 60, time.time() - 60))
    mapped_file = open(tmp_path / "fastrtps_port7023", "r+b")
    mapping = mmap.mmap(mapped_file.fileno(), 4096)
    held = []
    for path, mode in ((tmp_path / "fastrtps_aaaaaaaaaaaaaaaa_el", fcntl.LOCK_EX),
                       (tmp_path / "fastrtps_port7013_sl", fcntl.LOCK_SH)):
        fd = os.open(path, os.O_RDONLY)  # another open file: what another process's lock looks like
        fcntl.flock(fd, mode | fcntl.LOCK_NB)
        held.append(fd)
    try:
        assert set(stale_names(tmp_path)) == {"fastrtps_0123456789abcdef", "fastrtps_port7011",
                                              "fastdds_fedcba9876543210", "fastrtps_bbbbbbbbbbbbbbbb"}
        report = clean_stale_shm(tmp_path)
        assert sorted(report.removed) == sorted([
            "fastrtps_0123456789abcdef", "fastrtps_0123456789abcdef_el", "fastdds_fedcba9876543210",
            "fastdds_fedcba9876543210_el", "fastrtps_port7011", "fastrtps_port7011_sl", "sem.fastrtps_port7011_mutex",
            "fastrtps_port7021", "sem.fastrtps_port7021_mutex"])
        assert report.in_use == ["fastrtps_aaaaaaaaaaaaaaaa", "fastrtps_port7013", "fastrtps_port7023"]
        assert report.young == ["fastrtps_bbbbbbbbbbbbbbbb"] and report.busy == []
        assert report.orphans == ["fastrtps_port7021"]
        assert shm_names(tmp_path) == ["fastrtps_aaaaaaaaaaaaaaaa", "fastrtps_bbbbbbbbbbbbbbbb", "fastrtps_port7013"]
        assert orphan_ports(tmp_path, 0.0) == ["fastrtps_port7023", "fastrtps_port7025"]
        assert (tmp_path / "fastrtps_cccccccccccccccc").exists() and (tmp_path / "unrelated_file").exists()
        assert (tmp_path / "sem.fastrtps_port7013_mutex").exists() and (tmp_path / "fastrtps_aaaaaaaaaaaaaaaa").exists()

    finally:
        for fd in held:
            os.close(fd)
        mapping.close()
        mapped_file.close()


def _lock_files_of(pid: int) -> set[str]:
    """Return the Fast DDS lock files ``pid`` holds open (from /proc/<pid>/fd)."""
    from flocking_ros.shm import LOCK_FILE

    found = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("/dev/shm/") and LOCK_FILE.match(target[len("/dev/shm/"):]):
            found.add(target[len("/dev/shm/"):])
    return found


def _echo_process() -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", ECHO], stdout=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    return proc


def _wait(predicate: Any, timeout: float, step: float = 0.1) -> Any:
    deadline = time.monotonic() + timeout
    value = predicate()
    while not value and time.monotonic() < deadline:
        time.sleep(step)
        value = predicate()
    return value


@pytest.fixture()
def echoes(ros_env_factory) -> Iterator[tuple[subprocess.Popen, subprocess.Popen]]:
    with ros_env_factory(46):
        doomed, living = _echo_process(), _echo_process()
        try:
            yield doomed, living
        finally:
            for proc in (doomed, living):
                if proc.poll() is None:
                    os.killpg(proc.pid, signal.SIGINT)
                    try:
                        proc.wait(timeout=10)
                    except subprocess.TimeoutExpired:
                        os.killpg(proc.pid, signal.SIGKILL)
                        proc.wait(timeout=10)


def _ping(tag: str, timeout: float = 30.0) -> bool:
    """Whether the echo node answers ``tag`` on /shm_pong, from a node of this process made now."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String

    context = Context()
    rclpy.init(context=context)
    heard: list[str] = []
    try:
        node = Node("shm_pinger", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        ping = node.create_publisher(String, "/shm_ping", 10)
        node.create_subscription(String, "/shm_pong", lambda msg: heard.append(getattr(msg, "data")), 10)
        deadline = time.monotonic() + timeout
        sent = 0.0
        while f"pong {tag}" not in heard and time.monotonic() < deadline:
            if time.monotonic() - sent > 0.5:
                ping.publish(String(data=tag))
                sent = time.monotonic()
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return f"pong {tag}" in heard


def test_killed_node_cleaned_living_node_untouched(echoes: tuple[subprocess.Popen, subprocess.Popen]) -> None:
    from flocking_ros.shm import LOCK_FILE, clean_stale_shm, name_files, stale_names

    doomed, living = echoes
    doomed_locks = _wait(lambda: _lock_files_of(doomed.pid), 30.0)
    living_locks = _wait(lambda: _lock_files_of(living.pid), 30.0)
    assert doomed_locks and living_locks
    assert _ping("before")
    name = lambda lock: re.sub(LOCK_FILE, r"\g<name>", lock)  # noqa: E731
    living_names = {name(lock) for lock in living_locks}
    doomed_only = {name(lock) for lock in doomed_locks} - living_names  # a shared port stays: the living use it
    assert doomed_only, "the killed node has no segment of its own"
    inodes = {path: path.stat().st_ino for n in living_names for path in name_files(n)}

    os.killpg(doomed.pid, signal.SIGKILL)
    doomed.wait(timeout=10)
    stale = stale_names()  # (or gone already: other sessions' cleaners and Fast DDS itself run at any time)
    assert all(n in stale or not name_files(n) for n in doomed_only)
    segments = {n for n in doomed_only if "_port" not in n}  # its own, by a random name
    assert segments
    removed: list[str] = []

    def cleaned() -> bool:
        removed.extend(clean_stale_shm().removed)
        # A port number is reused by the next participant that takes it: gone, or held by a living process.
        return not any(name_files(n) for n in segments) and not doomed_only & set(stale_names())

    assert _wait(cleaned, 30.0, step=0.25), "the killed node's files are still there"
    assert not living_names & set(stale_names())  # still locked by the living node
    assert {path: path.stat().st_ino for path in inodes} == inodes  # the very same files
    assert _ping("after")  # a node started after the cleaning talks to the living one
    assert living.poll() is None
