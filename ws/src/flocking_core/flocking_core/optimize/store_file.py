"""The results database as a file: its tables, and one writer at a time.

``open_database`` opens it and (for writing) creates or upgrades its tables; a file that is not a
results database raises ``sqlite3.DatabaseError`` before anything is written to it.

One writer per results database: an OS lock on ``<database>.lock`` beside it,
``flock(2)`` on the lock file, held for as long as the store is open for writing; the holder's pid
is written in the file so that a refused second writer can say who holds it. The kernel drops the
lock when its process dies (even by SIGKILL), so a lock file left by a dead process blocks nothing:
the next writer takes the lock and writes its own pid. The file itself is never removed (removing a
lock file while another process waits on it would let two writers in).
"""
from __future__ import annotations

import errno
import fcntl
import os
import sqlite3
from pathlib import Path

__all__ = ["StoreInUse", "StoreLock", "open_database", "SCHEMA"]

SCHEMA = """
CREATE TABLE IF NOT EXISTS experiments (
    name TEXT PRIMARY KEY,
    config_hash TEXT NOT NULL,
    yaml TEXT NOT NULL,
    resolved TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS trials (
    experiment TEXT NOT NULL,
    key TEXT NOT NULL,
    condition TEXT NOT NULL,
    run INTEGER NOT NULL,
    method TEXT NOT NULL,
    cycle INTEGER NOT NULL,
    phase TEXT NOT NULL,
    point INTEGER NOT NULL,
    value REAL,
    iteration INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    world TEXT NOT NULL,
    theta REAL NOT NULL,
    controller TEXT NOT NULL,
    V REAL, N REAL, C_param REAL, M REAL, K0 REAL, K1 REAL, K2 REAL, P REAL,
    T REAL NOT NULL,
    D REAL NOT NULL,
    I REAL NOT NULL,
    C REAL NOT NULL,
    completed INTEGER NOT NULL,
    failures INTEGER NOT NULL,
    timestamp REAL NOT NULL,
    PRIMARY KEY (experiment, key)
);
CREATE INDEX IF NOT EXISTS trials_by_run ON trials (experiment, condition, run, method);
CREATE TABLE IF NOT EXISTS runs (
    experiment TEXT NOT NULL,
    condition TEXT NOT NULL,
    run INTEGER NOT NULL,
    method TEXT NOT NULL,
    done INTEGER NOT NULL,
    summary TEXT NOT NULL,
    updated REAL NOT NULL,
    PRIMARY KEY (experiment, condition, run, method)
);
CREATE TABLE IF NOT EXISTS sessions (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    experiment TEXT NOT NULL,
    argv TEXT NOT NULL,
    start REAL NOT NULL,
    last_seen REAL NOT NULL,
    end REAL,
    trials_evaluated INTEGER NOT NULL DEFAULT 0,
    trials_replayed INTEGER NOT NULL DEFAULT 0,
    code TEXT
);
"""


def open_database(path: Path, readonly: bool) -> sqlite3.Connection:
    """Open the database ``path`` and (for writing) create or upgrade its tables; sqlite3.DatabaseError if not ours."""
    if readonly:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=30.0)
    else:
        conn = sqlite3.connect(str(path), timeout=30.0)
    try:
        tables = {row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if tables and "trials" not in tables:  # another program's database: leave it as it is
            raise sqlite3.DatabaseError("an SQLite database without a trials table")
        if not readonly:
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=NORMAL")
            conn.executescript(SCHEMA)
            cols = {row[1] for row in conn.execute("PRAGMA table_info(sessions)")}
            if "code" not in cols:  # stores created before sessions recorded the code fingerprint
                conn.execute("ALTER TABLE sessions ADD COLUMN code TEXT")
            conn.commit()
        conn.execute("SELECT 1 FROM trials LIMIT 1")
    except BaseException:
        conn.close()
        raise
    return conn


class StoreInUse(RuntimeError):
    """Another live process holds the results database (``pid``: its pid, or 0 when unknown)."""

    def __init__(self, path: Path, pid: int) -> None:
        self.path, self.pid = path, pid
        who = f"pid {pid}" if pid else "another process"
        super().__init__(f"{path} is in use by {who} (another flock optimize on this database?): wait for it to "
                         "finish or use another database")


class StoreLock:
    """The exclusive lock of the database ``path``; ``StoreInUse`` at once when another process holds it."""

    def __init__(self, path: Path) -> None:
        self.path = Path(f"{path}.lock")
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as error:
            holder = self._holder()
            os.close(self.fd)
            if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise StoreInUse(path, holder) from None
            raise
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, f"{os.getpid()}\n".encode(), 0)

    def _holder(self) -> int:
        """Return the pid written in the lock file (0 when unreadable or not yet written)."""
        try:
            text = os.pread(self.fd, 32, 0).decode("ascii", "replace").strip()
        except OSError:
            return 0
        return int(text) if text.isdigit() else 0

    def release(self) -> None:
        """Empty the lock file and release the lock (idempotent)."""
        if self.fd < 0:
            return
        try:
            os.ftruncate(self.fd, 0)
        finally:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = -1
