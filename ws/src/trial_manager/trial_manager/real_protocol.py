"""The paper's real-robot protocol (section IV-B, Fig. 8) on the simulated ROS 2 graph.

Fixed LD parameters (``LDParams.default()`` or a YAML file) except N, which takes the values
``n_values`` (0..9: N = 0 is no interaction and no normalisation by N); ``trials_per_n`` trials per N
value, under each failure rate in ``thetas`` (NF = 0, F = ``task.F_DEFAULT_THETA``); ``timeout`` s
per trial (210 s in the paper); the ``real`` world's 10 robots; every trial runs through the graph
(``graph.Graph`` brings up simulator, trial manager and LD nodes; ``client.TrialClient`` sends the
goals), on the pybullet backend by default.

Trial k of every (theta, N) cell uses seed ``seed + k``: the same start poses (and failure draws)
in every cell, i.e. common random numbers across N and theta. Trials run in the order
k, then theta, then N, so that a run cut short still has balanced cells.

Every finished trial is appended to ``OUT/trials.jsonl`` (one JSON object per line, flushed and
fsynced); a resumed run skips the (theta, N, k) cells already there, so a killed run repeats
nothing. The file's first line holds the configuration; resuming with another world, timeout,
backend or parameter set is refused.

Analysis: one-way ANOVA (``scipy.stats.f_oneway``) of C at N = 4 against N = 0 (per theta and
pooled over theta), and of F against NF (pooled over N and per N), each judged at p < .01.
Figure: mean performance -C with standard-deviation error bars against N, one line per condition.
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

from ld_flocking.params import LDParams

from .task import F_DEFAULT_THETA

RESULTS_FILE = "trials.jsonl"
FIGURE_FILE = "real_protocol.png"
ANOVA_FILE = "anova.json"
ALPHA = 0.01


@dataclass
class ProtocolConfig:
    """What one protocol run does (see the module docstring)."""

    n_values: tuple[int, ...] = tuple(range(10))
    trials_per_n: int = 10
    thetas: tuple[float, ...] = (0.0, F_DEFAULT_THETA)
    timeout: float = 210.0
    backend: str = "pybullet"
    world: str = "real"
    params: LDParams = field(default_factory=LDParams.default)
    seed: int = 1
    out: str = "results/real_protocol"

    def validate(self) -> None:
        if self.trials_per_n < 1:
            raise ValueError(f"--trials-per-n must be at least 1, got {self.trials_per_n}")
        if not self.n_values:
            raise ValueError("--n-values: give at least one N value")
        for n in self.n_values:
            if int(n) != n or not 0 <= n <= 9:
                raise ValueError(f"--n-values: N must be an integer in 0..9, got {n}")
        if len(set(self.n_values)) != len(self.n_values):
            raise ValueError(f"--n-values: repeated N value in {list(self.n_values)}")
        if not self.thetas:
            raise ValueError("--thetas: give at least one failure rate")
        for theta in self.thetas:
            if not (math.isfinite(theta) and 0.0 <= theta <= 1.0):
                raise ValueError(f"--thetas: theta must be in [0, 1], got {theta}")
        if len(set(self.thetas)) != len(self.thetas):
            raise ValueError(f"--thetas: repeated theta in {list(self.thetas)}")
        if not (math.isfinite(self.timeout) and self.timeout > 0):
            raise ValueError(f"--timeout must be a positive number of seconds, got {self.timeout}")

    def header(self) -> dict:
        """The fields a resumed run must share with the stored one."""
        return {"world": self.world, "backend": self.backend, "timeout": float(self.timeout),
                "seed": int(self.seed), "params": {k: float(v) for k, v in self.params.as_dict().items() if k != "N"}}

    def cells(self) -> list[tuple[float, int, int]]:
        """(theta, N, k) of every trial, in run order."""
        return [(float(theta), int(n), k) for k in range(self.trials_per_n) for theta in self.thetas
                for n in self.n_values]


def _key(theta: float, n: int, k: int) -> str:
    return f"theta={float(theta)!r},N={int(n)},k={int(k)}"


def load_results(path: str | Path) -> tuple[dict | None, list[dict]]:
    """The header and the trial records of a results file (a torn last line is ignored)."""
    path = Path(path)
    if not path.exists():
        return None, []
    header, records = None, []
    lines = path.read_text(encoding="utf-8").splitlines()
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:
            if number == len(lines):  # a run killed while writing its last line
                break
            raise ValueError(f"{path}:{number}: not a JSON line") from None
        if entry.get("type") == "header":
            header = entry["config"]
        elif entry.get("type") == "trial":
            records.append(entry)
    return header, records


def _append(path: Path, entry: dict) -> None:
    with open(path, "a", encoding="utf-8") as handle:
        handle.write(json.dumps(entry, sort_keys=True) + "\n")
        handle.flush()
        os.fsync(handle.fileno())


def _repair_tail(path: Path) -> None:
    """Drop a torn last line (no trailing newline) so the next append starts on a fresh line."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        path.write_bytes(data[: data.rfind(b"\n") + 1])


def ros_environment() -> dict[str, str]:
    """Keep DDS on this host and on a domain of this process's own (unless the caller chose one)."""
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    return {k: os.environ[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}


def run_protocol(config: ProtocolConfig, client=None, progress: Callable[[str], None] | None = None,
                 ready_timeout: float = 180.0) -> list[dict]:
    """Run every trial not yet in ``OUT/trials.jsonl`` and return all the run's trial records.

    ``client``: a connected ``TrialClient`` of a graph already up on ``config.world`` and
    ``config.backend``; without one, a graph is brought up (and down) here, only if a trial is left.
    """
    config.validate()
    say = progress or (lambda line: None)
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / RESULTS_FILE
    _repair_tail(path)
    header, records = load_results(path)
    if header is None:
        _append(path, {"type": "header", "config": config.header()})
    elif header != config.header():
        raise ValueError(f"{path} holds a run with another configuration ({json.dumps(header, sort_keys=True)}); "
                         "use another --out or the same options")
    done = {r["key"]: r for r in records}
    wanted = config.cells()
    todo = [cell for cell in wanted if _key(*cell) not in done]
    say(f"real protocol: {len(wanted)} trials ({len(config.n_values)} N values x {config.trials_per_n} trials x "
        f"{len(config.thetas)} thetas), {len(wanted) - len(todo)} already in {path}, {len(todo)} to run")
    if todo:
        graph = None
        started = time.monotonic()
        if client is None:
            from .client import TrialClient
            from .graph import Graph, GraphConfig

            env = ros_environment()
            graph = Graph(GraphConfig(world=config.world, backend=config.backend, log_dir=str(out / "logs"))).start()
            try:
                client = TrialClient(timeout=60.0)
                client.wait_ready(_world_robots(config.world), timeout=ready_timeout)
            except BaseException:
                if client is not None:
                    client.close()
                graph.stop()
                raise
            say(f"graph up ({config.backend}, {config.world}, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}) "
                f"in {time.monotonic() - started:.1f} s")
        try:
            for index, (theta, n, k) in enumerate(todo, 1):
                seed = config.seed + k
                outcome = _run_trial(client, theta, seed, config.timeout, config.params.replace(N=float(n)))
                record = {"type": "trial", "key": _key(theta, n, k), "theta": theta, "N": n, "k": k, "seed": seed,
                          "T": outcome.T, "D": outcome.D, "I": outcome.I, "C": outcome.C,
                          "completed": bool(outcome.completed), "failures": int(outcome.failures),
                          "wall_s": round(outcome.wall_s, 3), "finished_at": time.time()}
                _append(path, record)
                done[record["key"]] = record
                say(f"[{index}/{len(todo)}] theta={theta:g} N={n} k={k} seed={seed}: C={outcome.C:.3f} "
                    f"T={outcome.T:.1f} s {'completed' if outcome.completed else 'timeout'} "
                    f"failures={outcome.failures} ({outcome.wall_s:.1f} s wall)")
        finally:
            if graph is not None:
                client.close()
                graph.stop()
    return [done[_key(*cell)] for cell in wanted if _key(*cell) in done]


def _run_trial(client, theta: float, seed: int, timeout: float, params: LDParams, tries: int = 20):
    """One trial; retried while the manager reports a not-yet-discovered service (no result was made).

    A guard for loaded machines: the trial manager waits up to 10 s for an LD node's parameter
    service to be discovered and otherwise aborts the goal (``... is not available``).
    """
    from .client import TrialRejected

    for attempt in range(tries):
        try:
            return client.run_trial(world="", theta=theta, seed=seed, timeout=timeout, params=params)
        except TrialRejected as error:
            if "is not available" not in str(error) or attempt == tries - 1:
                raise
            time.sleep(1.0)
    raise AssertionError("unreachable")


def _world_robots(world: str) -> int:
    from swarm_sim.world import load_world

    return load_world(world).robots


# ---------------------------------------------------------------------------------------- analysis
def _costs(records: Iterable[dict], theta: float | None = None, n: int | None = None) -> list[float]:
    return [r["C"] for r in records
            if (theta is None or r["theta"] == theta) and (n is None or r["N"] == n)]


def _anova(name: str, a_label: str, a: list[float], b_label: str, b: list[float]) -> dict:
    import numpy as np
    from scipy.stats import f_oneway

    row = {"comparison": name, "a": a_label, "b": b_label, "n_a": len(a), "n_b": len(b),
           "mean_C_a": float(np.mean(a)) if a else math.nan, "mean_C_b": float(np.mean(b)) if b else math.nan}
    if len(a) >= 2 and len(b) >= 2 and (np.ptp(a) > 0 or np.ptp(b) > 0):
        result = f_oneway(a, b)
        row.update(F=float(result.statistic), p=float(result.pvalue), significant=bool(result.pvalue < ALPHA))
    else:
        row.update(F=math.nan, p=math.nan, significant=None, note="too few trials (or no variance) for ANOVA")
    return row


def condition_name(theta: float) -> str:
    return "NF" if theta == 0 else ("F" if theta == F_DEFAULT_THETA else f"theta={theta:g}")


def analyse(records: list[dict]) -> list[dict]:
    """The ANOVA rows: N = 4 vs N = 0 (per theta, pooled), F vs NF (pooled over N, per N)."""
    thetas = sorted({r["theta"] for r in records})
    ns = sorted({r["N"] for r in records})
    rows = []
    if 0 in ns and 4 in ns:
        for theta in thetas:
            rows.append(_anova(f"N=4 vs N=0 ({condition_name(theta)})", "N=4", _costs(records, theta, 4),
                               "N=0", _costs(records, theta, 0)))
        if len(thetas) > 1:
            rows.append(_anova("N=4 vs N=0 (pooled over theta)", "N=4", _costs(records, None, 4),
                               "N=0", _costs(records, None, 0)))
    if 0.0 in thetas and len(thetas) > 1:
        for theta in thetas:
            if theta == 0.0:
                continue
            cond = condition_name(theta)
            rows.append(_anova(f"{cond} vs NF (pooled over N)", cond, _costs(records, theta), "NF",
                               _costs(records, 0.0)))
            for n in ns:
                rows.append(_anova(f"{cond} vs NF (N={n})", cond, _costs(records, theta, n), "NF",
                                   _costs(records, 0.0, n)))
    return rows


def format_anova(rows: list[dict]) -> str:
    """A Markdown table of the ANOVA rows."""
    lines = ["| comparison | trials | mean C (a) | mean C (b) | F | p | p < .01 |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        sig = {True: "yes", False: "no", None: "n/a"}[r["significant"]]
        lines.append(f"| {r['comparison']} | {r['n_a']} vs {r['n_b']} | {r['mean_C_a']:.3f} | {r['mean_C_b']:.3f} | "
                     f"{r['F']:.3f} | {_p(r['p'])} | {sig} |")
    return "\n".join(lines)


def _p(p: float) -> str:
    if math.isnan(p):
        return "n/a"
    return f"{p:.2e}" if p < 1e-3 else f"{p:.4f}"


def summary_table(records: list[dict]) -> str:
    """Per condition and N: trials, mean and std of -C, completion rate, mean failures."""
    import numpy as np

    lines = ["| condition | N | trials | mean -C | std -C | completion | mean failures |", "|---|---|---|---|---|---|---|"]
    for theta in sorted({r["theta"] for r in records}):
        for n in sorted({r["N"] for r in records}):
            cell = [r for r in records if r["theta"] == theta and r["N"] == n]
            if not cell:
                continue
            perf = -np.array([r["C"] for r in cell])
            std = float(perf.std(ddof=1)) if len(perf) > 1 else 0.0
            lines.append(f"| {condition_name(theta)} | {n} | {len(cell)} | {perf.mean():.3f} | {std:.3f} | "
                         f"{np.mean([r['completed'] for r in cell]):.0%} | {np.mean([r['failures'] for r in cell]):.1f} |")
    return "\n".join(lines)


def plot(records: list[dict], path: str | Path, title: str = "") -> Path:
    """Fig. 8: mean performance -C (error bars: one standard deviation) against N, one line per condition."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(6.0, 4.0), dpi=120)
    thetas = sorted({r["theta"] for r in records})
    for index, theta in enumerate(thetas):
        ns = sorted({r["N"] for r in records if r["theta"] == theta})
        perf = [-np.array(_costs(records, theta, n)) for n in ns]
        means = [p.mean() for p in perf]
        stds = [p.std(ddof=1) if len(p) > 1 else 0.0 for p in perf]
        offset = (index - (len(thetas) - 1) / 2) * 0.08
        ax.errorbar(np.array(ns) + offset, means, yerr=stds, marker="os^v"[index % 4], capsize=3,
                    label=f"{condition_name(theta)} (theta = {theta:g})")
    ax.set_xlabel("N, maximum number of visible neighbours")
    ax.set_ylabel("performance -C (mean, error bars 1 std)")
    ax.set_xticks(sorted({r["N"] for r in records}))
    ax.grid(alpha=0.3)
    ax.legend()
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def finish(config: ProtocolConfig, records: list[dict]) -> tuple[list[dict], Path]:
    """Write the ANOVA (JSON) and the figure next to the results; return the rows and the figure's path."""
    rows = analyse(records)
    out = Path(config.out)
    (out / ANOVA_FILE).write_text(json.dumps(rows, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    counts = {}
    for r in records:
        counts[(r["theta"], r["N"])] = counts.get((r["theta"], r["N"]), 0) + 1
    per_cell = sorted(set(counts.values()))
    title = (f"{config.world} world, {config.backend}, {config.timeout:g} s trials, "
             f"{'/'.join(map(str, per_cell))} trials per point")
    figure = plot(records, out / FIGURE_FILE, title)
    return rows, figure
