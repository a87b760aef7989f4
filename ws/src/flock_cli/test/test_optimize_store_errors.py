"""The results database fails clearly (issue 20): a damaged file is one line, a busy one is refused.

Through the real command line (``python -m flock_cli``) with the synthetic evaluator (no engine):
- a truncated database, a file overwritten with garbage and another program's SQLite database give
  one stderr line naming the file and what to do, exit status 2, no traceback, and stay as they were;
- a second ``flock optimize`` on a database that a first one is writing is refused at once with the
  first one's pid; the first run then finishes with exactly the data of an undisturbed run;
- the lock of a process that died (SIGKILL) blocks nothing: the same command resumes.
"""
from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import pytest

HERE = Path(__file__).resolve().parent
CORE_TESTS = HERE.parent.parent / "flocking_core" / "test"  # the synthetic evaluator, snapshot()
sys.path.insert(0, str(CORE_TESTS))

from test_optimize_runner import snapshot  # type: ignore[import-not-found]  # noqa: E402  (on sys.path above)

SYNTHETIC = "test_optimize_synthetic:evaluate"
HOLD = "optimize_hold:hold"


def env(**extra: str) -> dict[str, str]:
    """Return the environment of a ``flock`` subprocess: this process's, the test helpers importable."""
    e = dict(os.environ, **extra)
    paths = [str(HERE), str(CORE_TESTS), *e.get("PYTHONPATH", "").split(os.pathsep)]
    e["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(p for p in paths if p))
    return e


def optimize(db: Path, evaluator: str = SYNTHETIC) -> list[str]:
    return [sys.executable, "-m", "flock_cli", "optimize", "--experiment", "smoke", "--db", str(db), "--runs", "1",
            "--quiet", "--evaluator", evaluator]


def flock(argv: list[str], **extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(argv, env=env(**extra), capture_output=True, text=True, timeout=180)


def one_line(result: subprocess.CompletedProcess[str], *needles: str) -> str:
    """Assert status 2 and a single stderr line holding every needle; return the line."""
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert all(needle in lines[0] for needle in needles), lines[0]
    return lines[0]


def wait_for(condition: Callable[[], Any], what: str, timeout: float = 120.0) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, Any]:
    """smoke.yaml, run 0, with the synthetic evaluator, undisturbed: the database and its snapshot."""
    db = tmp_path_factory.mktemp("ref") / "ref.sqlite"
    out = flock(optimize(db))
    assert out.returncode == 0, out.stderr
    trials, runs, _ = snapshot(db, "smoke")
    assert trials and all(r["done"] for r in runs.values())
    return db, (trials, runs)


def _truncated(path: Path, ref: Path) -> None:
    data = ref.read_bytes()
    path.write_bytes(data[:len(data) // 2])


def _garbage(path: Path, ref: Path) -> None:
    path.write_bytes(b"these are not the results you are looking for\n" * 200)


def _foreign(path: Path, ref: Path) -> None:
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE notes (text TEXT)")
    con.commit()
    con.close()


@pytest.mark.parametrize("damage, reason", [(_truncated, "malformed"), (_garbage, "file is not a database"),
                                            (_foreign, "without a trials table")])
def test_a_damaged_database_is_one_line_naming_it(tmp_path, reference, damage, reason):
    db = tmp_path / "results.sqlite"
    damage(db, reference[0])
    before = db.read_bytes()
    flock_py = [sys.executable, "-m", "flock_cli"]
    for argv in (optimize(db), [*flock_py, "report", str(db), "--out", str(tmp_path / "r")],
                 [*flock_py, "study", "findings", "--db", str(db), "--out", str(tmp_path / "s")]):
        line = one_line(flock(argv), str(db), "is not a results database", reason, "move it aside")
        assert line.startswith(f"flock {argv[3]}: error: "), line
    assert db.read_bytes() == before  # nothing written into someone's file


def test_a_second_optimize_is_refused_with_the_first_ones_pid(tmp_path, reference):
    db, hold = tmp_path / "busy.sqlite", tmp_path / "hold"
    hold.mkdir()
    first = subprocess.Popen(optimize(db, HOLD), env=env(FLOCK_TEST_HOLD=str(hold)), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: (hold / "started").exists() or first.poll() is not None, "the first run's first trials")
        assert first.poll() is None, first.communicate()
        lock = Path(f"{db}.lock")
        assert lock.read_text().strip() == str(first.pid)
        started = time.monotonic()
        second = flock(optimize(db))  # the plain evaluator: it would finish at once if it were let in
        one_line(second, str(db), f"in use by pid {first.pid}")
        assert time.monotonic() - started < 60.0
        (hold / "release").touch()
        _, err = first.communicate(timeout=180)
        assert first.returncode == 0, err
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    trials, runs, sessions = snapshot(db, "smoke")
    assert (trials, runs) == reference[1]  # the first run's data, whole and as if undisturbed
    assert len(sessions) == 1 and sessions[0]["end"] is not None  # the refused run left no trace


def test_the_lock_of_a_killed_run_blocks_nothing(tmp_path, reference):
    db, hold = tmp_path / "killed.sqlite", tmp_path / "hold"
    hold.mkdir()
    first = subprocess.Popen(optimize(db, HOLD), env=env(FLOCK_TEST_HOLD=str(hold)), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    try:
        wait_for(lambda: (hold / "started").exists() or first.poll() is not None, "the first run's first trials")
        assert first.poll() is None
        first.send_signal(signal.SIGKILL)
        assert first.wait(timeout=30) == -signal.SIGKILL
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert Path(f"{db}.lock").read_text().strip() == str(first.pid)  # a stale lock file, its process dead
    again = flock(optimize(db))
    assert again.returncode == 0, again.stderr
    assert snapshot(db, "smoke")[:2] == reference[1]
