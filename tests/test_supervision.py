"""Supervision of the graph's processes, and flock's children never outliving it.

- the supervisor (flock_bringup.supervisor) restarts a process that exits, with a doubling delay and one
  line per restart on stderr, and gives up on one that keeps failing at start-up (status 2);
- ``flock up`` (a subprocess) on SIGTERM stops every process it started within a few seconds; a
  trial manager killed under it is restarted, not the end of the graph;
- ``flock run-trial`` whose trial manager is SIGKILLed mid-trial fails with one error line and status 1
  within ``lost_after`` + a few seconds (``trial_manager.client.GraphLost``), while supervision restarts
  the manager;
- ``ROS_SECURITY_ENABLE=true``: flock and the node mains refuse to start, status 2.
DDS traffic stays on this host (ros_env_factory); every wait is bounded.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from flock_bringup.supervisor import RestartPolicy, Supervisor

TINY = str(Path(__file__).parent / "fixtures" / "tiny5.yaml")
FAST = RestartPolicy(first_delay=0.2, max_delay=0.8, reset_after=30.0, quick_s=5.0, max_quick_failures=3)


def _children(pid: int) -> dict[int, str]:
    """Return the child processes of ``pid`` (from /proc), pid -> command line."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                found[int(entry.name)] = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError, IndexError):
            continue
    return found


def _alive(pid: int) -> bool:
    """Whether ``pid`` is a live (not zombie) process."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_for(predicate, timeout: float, step: float = 0.1):
    """Poll ``predicate`` until it returns something true or ``timeout`` s pass; return its last value."""
    deadline = time.monotonic() + timeout
    value = predicate()
    while not value and time.monotonic() < deadline:
        time.sleep(step)
        value = predicate()
    return value


def _flock(*args: str, **kwargs) -> subprocess.Popen:
    """Start ``flock ARGS`` (the module) with its stderr piped."""
    return subprocess.Popen([sys.executable, "-m", "flock_cli", *args], stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def _pid(sup: Supervisor, name: str) -> int:
    """Return the pid of the process ``name`` now."""
    proc = sup.children[name].proc
    assert proc is not None
    return proc.pid


def _stderr(proc: subprocess.Popen) -> str:
    """Return the rest of ``proc``'s piped stderr."""
    assert proc.stderr is not None
    return proc.stderr.read()


def test_supervisor_restarts_with_backoff_and_gives_up_on_startup_failures(capfd):
    sup = Supervisor(FAST)
    try:
        sup.add("sleeper", ["sleep", "60"], dict(os.environ))
        sup.add("broken", [sys.executable, "-c", "import sys; sys.exit(2)"], dict(os.environ))
        first = _pid(sup, "sleeper")
        sup.kill("sleeper")
        assert _wait_for(lambda: sup.children["sleeper"].restarts == 1 and not sup.failed().count("sleeper"), 30)
        assert _pid(sup, "sleeper") != first
        assert _wait_for(lambda: sup.given_up() == ["broken"], 30)
        sup.kill("sleeper")
        assert _wait_for(lambda: sup.children["sleeper"].restarts == 2, 30)
        sup.kill("sleeper", restart=False)
        assert _wait_for(lambda: "sleeper" in sup.failed(), 30)
        # Killed for good: no restart is (or will be) scheduled; it stays down.
        child = sup.children["sleeper"]
        assert child.restarts == 2 and not child.respawn and child.restart_at is None
    finally:
        sup.stop()
    err = capfd.readouterr().err
    assert "flock: sleeper exited with status -9; restarting in 0.2 s (restart 1)" in err
    assert "flock: sleeper exited with status -9; restarting in 0.4 s (restart 2)" in err
    assert "broken exited with status 2 3 times in a row" in err and "not restarting it" in err


def test_flock_up_supervises_and_stops_every_child_on_sigterm(ros_env_factory, tmp_path):
    from trial_manager.client import TrialClient

    with ros_env_factory(11):
        proc = _flock("up", "--world", TINY, "--watchdog", "1.0")
        try:
            kids = _wait_for(lambda: len(_children(proc.pid)) >= 3 and _children(proc.pid), 30)
            assert kids, "flock up did not start its processes"
            manager = [pid for pid, cmd in kids.items() if "trial_manager.manager_node" in cmd]
            assert len(manager) == 1
            with TrialClient(timeout=30.0) as client:  # the manager is up (a SIGKILL is no start-up failure)
                assert client.action.wait_for_server(timeout_sec=120.0), "the trial manager never came up"
            os.kill(manager[0], signal.SIGKILL)
            restarted = _wait_for(lambda: [p for p, c in _children(proc.pid).items()
                                           if "trial_manager.manager_node" in c and p != manager[0]], 60)
            assert restarted and proc.poll() is None, "the graph did not survive its trial manager"
            everyone = set(_children(proc.pid))
            proc.send_signal(signal.SIGTERM)
            status = proc.wait(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        err = _stderr(proc)
        assert status == 128 + signal.SIGTERM, err
        assert "flock: trial_manager exited with status -9; restarting in 0.5 s (restart 1)" in err
        assert _wait_for(lambda: not [p for p in everyone if _alive(p)], 30), [everyone, err]


def _trial_started(record: Path) -> bool:
    """Whether the trial manager has begun a trial (its marker or bag appeared in ``record``)."""
    return record.is_dir() and any(record.iterdir())


def test_run_trial_fails_clearly_when_the_trial_manager_dies(ros_env_factory, tmp_path):
    record = tmp_path / "rec"
    with ros_env_factory(12):
        proc = _flock("run-trial", "--world", TINY, "--mode", "realtime", "--bring-up", "--find-timeout", "1",
                      "--record-dir", str(record), "--timeout", "300")
        try:
            assert _wait_for(lambda: _trial_started(record), 60), "the trial did not start"
            manager = [p for p, c in _children(proc.pid).items() if "trial_manager.manager_node" in c]
            os.kill(manager[0], signal.SIGKILL)
            status = proc.wait(timeout=60)  # it fails (lost_after, 5 s, and more on a busy machine), never hangs
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        err = _stderr(proc)
        assert status == 1, err
        assert "flock run-trial: error:" in err and "Traceback" not in err, err
        assert "trial_manager exited with status -9; restarting" in err


def test_security_enable_is_refused(tmp_path):
    env = dict(os.environ, ROS_SECURITY_ENABLE="True")
    for argv in ([sys.executable, "-m", "flock_cli", "up", "--world", TINY],
                 [sys.executable, "-m", "swarm_sim.sim_node"], [sys.executable, "-m", "trial_manager.manager_node"]):
        done = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=60)
        assert done.returncode == 2, (argv, done.stderr)
        assert "error: ROS_SECURITY_ENABLE=true" in done.stderr and "HAVE_SECURITY 0" in done.stderr
        assert "docs/DEPLOYMENT.md" in done.stderr
