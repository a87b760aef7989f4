"""Embedded SQLite results store (stdlib sqlite3, WAL mode).

Tables (``store_file.SCHEMA``):
- ``experiments``: one row per experiment held (its YAML text, resolved configuration and hash);
  a store refuses to mix two configurations under one name.
- ``trials``: every finished trial, unique on (experiment, key); written as trials complete
  (one transaction per finished batch). A plain INSERT: storing a trial twice is an error, so a
  resumed experiment provably repeats none.
- ``runs``: the latest JSON summary of each optimisation run (rewritten as it advances).
- ``sessions``: one row per ``flock optimize`` invocation: start / last-seen / end wall time (Unix
  seconds), trials evaluated and replayed, and a fingerprint of the simulation code it ran.

One writer at a time: a store opened for writing holds ``<database>.lock`` (``store_file.StoreLock``), so a
second ``flock optimize`` on the same database is refused before it touches it (readers need no
lock). A file that is not a results database (truncated, overwritten, another program's) is one
StoreError naming it.
"""

from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

from .keys import ResultRow, TrialRequest
from .store_file import StoreInUse, StoreLock, open_database

__all__ = ["ResultStore", "StoreError", "check_not_in_use", "database_error"]


_PARAM_COLS = ("V", "N", "C_param", "M", "K0", "K1", "K2", "P")
_TRIAL_COLS = (
    "experiment", "key", "condition", "run", "method", "cycle", "phase", "point", "value", "iteration",
    "seed", "world", "theta", "controller", *_PARAM_COLS, "T", "D", "I", "C", "completed", "failures", "timestamp",
)


class StoreError(RuntimeError):
    """The results store cannot be used for this experiment (e.g. different configuration)."""


def database_error(path: Union[str, Path], err: sqlite3.Error) -> StoreError:
    """Return the one-line StoreError of an SQLite error on the database ``path``."""
    return StoreError(f"{path} is not a results database ({err}): move it aside or use another database")


def check_not_in_use(path: Union[str, Path]) -> None:
    """StoreError now when another live process writes to the database ``path`` (before a long start-up).

    Only an early answer: the lock that counts is the one ``ResultStore`` takes when it opens the file.
    """
    if Path(path).parent.is_dir():
        try:
            StoreLock(Path(path)).release()
        except StoreInUse as err:
            raise StoreError(str(err)) from None


class ResultStore:
    """SQLite results store at ``path`` (created, with parent folders, if missing).

    Opened for writing, it holds the database's lock until ``close``: StoreError "in use by pid N"
    when another live process holds it.
    """

    def __init__(self, path: Union[str, Path], readonly: bool = False) -> None:
        self.path = Path(path)
        self.lock: Optional[StoreLock] = None
        if readonly and not self.path.is_file():
            raise StoreError(f"no results database at {self.path}")
        if not readonly:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            try:
                self.lock = StoreLock(self.path)
            except StoreInUse as err:
                raise StoreError(str(err)) from None
        try:
            self.conn = open_database(self.path, readonly)
        except sqlite3.DatabaseError as err:
            self._unlock()
            raise database_error(self.path, err) from None
        except BaseException:
            self._unlock()
            raise

    def _unlock(self) -> None:
        if self.lock is not None:
            self.lock.release()
            self.lock = None

    def close(self) -> None:
        """Close the connection and release the database's lock."""
        try:
            self.conn.close()
        finally:
            self._unlock()

    def __enter__(self) -> "ResultStore":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ experiments

    def register_experiment(self, name: str, config_hash: str, yaml_text: str, resolved: dict) -> bool:
        """Record the experiment; True if new. StoreError if the name holds another configuration."""
        row = self.conn.execute("SELECT config_hash FROM experiments WHERE name = ?", (name,)).fetchone()
        if row is not None:
            if row[0] != config_hash:
                raise StoreError(
                    f"{self.path} already holds experiment '{name}' with a different configuration "
                    f"(stored {row[0]}, now {config_hash}); use another --db to start afresh"
                )
            return False
        self.conn.execute(
            "INSERT INTO experiments (name, config_hash, yaml, resolved, created) VALUES (?, ?, ?, ?, ?)",
            (name, config_hash, yaml_text, json.dumps(resolved, sort_keys=True), time.time()),
        )
        self.conn.commit()
        return True

    def experiments(self) -> List[dict]:
        """Every experiment held: name, config hash, YAML text, resolved configuration."""
        rows = self.conn.execute("SELECT name, config_hash, yaml, resolved, created FROM experiments ORDER BY created")
        return [
            {"name": n, "config_hash": h, "yaml": y, "resolved": json.loads(r), "created": c}
            for n, h, y, r, c in rows
        ]

    # ------------------------------------------------------------------ trials

    def count_trials(self, experiment: str, conditions: Optional[Sequence[str]] = None,
                     runs: Optional[int] = None) -> int:
        """Return the number of stored trials, optionally only of some conditions and runs < ``runs``."""
        sql = "SELECT COUNT(*) FROM trials WHERE experiment = ?"
        args: List[Any] = [experiment]
        if conditions is not None:
            sql += f" AND condition IN ({','.join('?' * len(conditions))})"
            args += list(conditions)
        if runs is not None:
            sql += " AND run < ?"
            args.append(runs)
        return int(self.conn.execute(sql, args).fetchone()[0])

    def lookup(self, experiment: str, keys: Sequence[str]) -> Dict[str, Tuple[int, ResultRow]]:
        """Return the stored (seed, result row) for those of ``keys`` (key strings) that are stored."""
        out: Dict[str, Tuple[int, ResultRow]] = {}
        for start in range(0, len(keys), 900):
            part = list(keys[start:start + 900])
            rows = self.conn.execute(
                f"SELECT key, seed, T, D, I, C, completed, failures FROM trials "
                f"WHERE experiment = ? AND key IN ({','.join('?' * len(part))})",
                [experiment, *part],
            )
            for k, seed, t, d, i, c, comp, fail in rows:
                out[k] = (int(seed), (float(t), float(d), float(i), float(c), bool(comp), int(fail)))
        return out

    def add_trials(self, experiment: str, items: Iterable[Tuple[TrialRequest, ResultRow]],
                   commit: bool = True) -> int:
        """Insert finished trials (one transaction); returns how many. Duplicates raise."""
        now = time.time()
        rows = []
        for req, res in items:
            p = req.params.as_array()
            k = req.key
            rows.append((
                experiment, k.as_str(), k.condition, k.run, k.method, k.cycle, k.phase, k.point,
                None if req.value != req.value else req.value, k.iteration, req.seed, req.world, req.theta,
                req.controller, *map(float, p), *res[:4], int(res[4]), int(res[5]), now,
            ))
        try:
            self.conn.executemany(
                f"INSERT INTO trials ({','.join(_TRIAL_COLS)}) VALUES ({','.join('?' * len(_TRIAL_COLS))})", rows
            )
        except sqlite3.IntegrityError as err:
            self.conn.rollback()
            raise StoreError(f"a trial was stored twice (this is a bug): {err}") from None
        if commit:
            self.conn.commit()
        return len(rows)

    def trials(self, experiment: str, **where: object) -> List[dict]:
        """Return the stored trials of an experiment as dicts, filtered by column equality, in key order."""
        sql = "SELECT * FROM trials WHERE experiment = ?"
        args: List[Any] = [experiment]
        for col, val in where.items():
            if col not in _TRIAL_COLS:
                raise ValueError(f"no trials column {col!r}")
            sql += f" AND {col} = ?"
            args.append(val)
        cur = self.conn.execute(sql + " ORDER BY key", args)
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r)) for r in cur]

    def race_costs(self, experiment: str) -> Iterable[Tuple[str, int, int, str, int, int, float]]:
        """(condition, run, cycle, raced parameter, point, iteration, C) of every race trial."""
        return self.conn.execute(
            "SELECT condition, run, cycle, phase, point, iteration, C FROM trials "
            "WHERE experiment = ? AND method = 'race' AND cycle > 0",
            (experiment,),
        )

    # ------------------------------------------------------------------ runs and sessions

    def put_run(self, experiment: str, summary: dict, commit: bool = True) -> None:
        """Insert or replace the summary of one optimisation run."""
        self.conn.execute(
            "INSERT OR REPLACE INTO runs (experiment, condition, run, method, done, summary, updated) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)",
            (experiment, summary["condition"], int(summary["run"]), summary["method"], int(bool(summary["done"])),
             json.dumps(summary, sort_keys=True), time.time()),
        )
        if commit:
            self.conn.commit()

    def runs(self, experiment: str, method: Optional[str] = None) -> List[dict]:
        """Run summaries of an experiment (optionally one method), by condition then run."""
        sql, args = "SELECT summary FROM runs WHERE experiment = ?", [experiment]
        if method is not None:
            sql += " AND method = ?"
            args.append(method)
        return [json.loads(s) for (s,) in self.conn.execute(sql + " ORDER BY method, condition, run", args)]

    def start_session(self, experiment: str, argv: Sequence[str], code: Optional[str] = None) -> int:
        """Open a session row (``code``: fingerprint of the simulation code); returns its id."""
        now = time.time()
        cur = self.conn.execute(
            "INSERT INTO sessions (experiment, argv, start, last_seen, code) VALUES (?, ?, ?, ?, ?)",
            (experiment, json.dumps(list(argv)), now, now, code),
        )
        self.conn.commit()
        if cur.lastrowid is None:
            raise StoreError(f"{self.path}: the session row was not created")
        return int(cur.lastrowid)

    def touch_session(self, session: int, evaluated: int, replayed: int, end: bool = False,
                      commit: bool = True) -> None:
        """Update a session's last-seen time and counters (and end time when ``end``)."""
        now = time.time()
        self.conn.execute(
            "UPDATE sessions SET last_seen = ?, trials_evaluated = ?, trials_replayed = ?, "
            "end = CASE WHEN ? THEN ? ELSE end END WHERE id = ?",
            (now, int(evaluated), int(replayed), int(end), now, session),
        )
        if commit:
            self.conn.commit()

    def sessions(self, experiment: str) -> List[dict]:
        """Session rows of an experiment, oldest first."""
        cur = self.conn.execute("SELECT * FROM sessions WHERE experiment = ? ORDER BY id", (experiment,))
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r)) for r in cur]

    def commit(self) -> None:
        """Commit pending writes."""
        self.conn.commit()
