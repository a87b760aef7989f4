"""Live progress of an experiment: one row per condition (and method) with rich, or plain lines.

Columns: cycle (lowest cycle reached over the condition's runs), runs done, trials done (stored,
replayed ones included), best cost so far (lowest evaluated mean cost over runs), trials per
second evaluated in this session, and an ETA from the share of races and evaluations left.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Dict, List, Optional, TextIO, Tuple

__all__ = ["LiveProgress", "PlainProgress", "make_progress", "condition_rows"]


def _fmt_time(seconds: float) -> str:
    if not math.isfinite(seconds) or seconds < 0:
        return "-"
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def condition_rows(runner, started: Dict[Tuple[str, str], float], t0: float) -> List[dict]:
    """Per (condition, method): cycle, runs done/total, trials, best cost, trials/s, ETA (s)."""
    groups: Dict[Tuple[str, str], list] = {}
    for (cond, run, method), job in runner.jobs.items():
        groups.setdefault((cond, method), []).append(((cond, run, method), job))
    now = time.time()
    rows = []
    for (cond, method), items in groups.items():
        jobs = [j for _, j in items]
        frac = sum(j.progress_fraction() for j in jobs) / len(jobs)
        f0 = started.setdefault((cond, method), frac)
        evaluated = sum(runner.evaluated_by_job.get(jid, 0) for jid, _ in items)
        elapsed = max(now - t0, 1e-9)
        eta = elapsed * (1.0 - frac) / (frac - f0) if frac > f0 else math.inf
        if frac >= 1.0:
            eta = 0.0
        if method == "race":
            cycle = f"{min(j.cycle for j in jobs)}/{runner.exp.cycles}"
        else:
            cycle = f"{100 * frac:.0f}% budget"
        rows.append({
            "condition": cond if method == "race" else f"{cond} [{method}]",
            "cycle": cycle,
            "runs": f"{sum(j.done for j in jobs)}/{len(jobs)}",
            "trials": sum(j.trials_told + j.eval_trials_used for j in jobs),
            "best": min(j.best_cost() for j in jobs),
            "rate": evaluated / elapsed,
            "eta": eta,
        })
    return rows


class LiveProgress:
    """A rich live table, refreshed after every finished chunk (at most 4 times a second)."""

    def __init__(self, title: str) -> None:
        from rich.console import Console
        from rich.live import Live

        self.title = title
        self.console = Console(stderr=True)
        self.live = Live(console=self.console, refresh_per_second=4, transient=False)
        self.t0 = time.time()
        self.started: Dict[Tuple[str, str], float] = {}
        self._on = False

    def _table(self, runner):
        from rich.table import Table

        table = Table(title=f"{self.title} - {runner.stats.evaluated} trials evaluated, "
                            f"{runner.stats.replayed} replayed, {_fmt_time(time.time() - self.t0)} elapsed")
        for col in ("condition", "cycle", "runs", "trials", "best cost", "trials/s", "ETA"):
            table.add_column(col, justify="left" if col == "condition" else "right")
        for r in condition_rows(runner, self.started, self.t0):
            best = "-" if not math.isfinite(r["best"]) else f"{r['best']:.4g}"
            table.add_row(r["condition"], r["cycle"], r["runs"], str(r["trials"]), best, f"{r['rate']:.0f}",
                          _fmt_time(r["eta"]))
        return table

    def __call__(self, runner) -> None:
        """Redraw the table for the runner's current state."""
        if not self._on:
            self.live.start()
            self._on = True
        self.live.update(self._table(runner))

    def close(self) -> None:
        """Stop the live display."""
        if self._on:
            self.live.stop()
            self._on = False


class PlainProgress:
    """Without a terminal: one line per finished run, to ``stream``."""

    def __init__(self, stream: TextIO = sys.stderr) -> None:
        self.stream = stream
        self.reported: set = set()

    def __call__(self, runner) -> None:
        """Write a line for every run finished since the last call."""
        for jid, job in runner.jobs.items():
            if job.done and jid not in self.reported:
                self.reported.add(jid)
                cond, run, method = jid
                best = job.best_cost()
                self.stream.write(
                    f"{cond} run {run} [{method}] done: best evaluated cost {best:.4g}, "
                    f"{job.trials_used} optimisation + {job.eval_trials_used} evaluation trials\n"
                )
                self.stream.flush()

    def close(self) -> None:
        """Do nothing (every line is flushed when written)."""


def make_progress(title: str, quiet: bool, stream: Optional[TextIO] = None):
    """LiveProgress on a terminal, PlainProgress otherwise, None when ``quiet``."""
    if quiet:
        return None
    stream = stream or sys.stderr
    if stream.isatty():
        return LiveProgress(title)
    return PlainProgress(stream)
