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

The analysis (one-way ANOVA of C, the figure of -C against N) is ``protocol_analysis``; ``finish``
writes it next to the results.
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from flocking_core.ld.params import LDParams
from flocking_core.trial.task import F_DEFAULT_THETA
from flocking_core.world.layout import load_world
from flocking_ros.sensing_mode import Sensing

from .protocol_analysis import analyse, condition_name, p_text, plot

if TYPE_CHECKING:
    from flock_bringup.graph import Graph
    from trial_manager.client import TrialClient, TrialOutcome

RESULTS_FILE = "trials.jsonl"
FIGURE_FILE = "real_protocol.png"
ANOVA_FILE = "anova.json"

Record = dict[str, Any]


@dataclass
class ProtocolConfig:
    """What one protocol run does (see the module docstring); ``timeout`` in s of simulated time."""

    n_values: tuple[int, ...] = tuple(range(10))
    trials_per_n: int = 10
    thetas: tuple[float, ...] = (0.0, F_DEFAULT_THETA)
    timeout: float = 210.0
    backend: str = "pybullet"
    world: str = "real"
    params: LDParams = field(default_factory=LDParams.default)
    seed: int = 1
    out: str = "results/real_protocol"
    sensing: str = Sensing.SIM.value  # sim (the simulator's ground truth) or tracker (camera -> overhead tracker)

    def validate(self) -> None:
        """Refuse an impossible configuration (ValueError naming the command-line option)."""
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

    def header(self) -> dict[str, Any]:
        """Return the fields a resumed run must share with the stored one."""
        return {"world": self.world, "backend": self.backend, "timeout": float(self.timeout),
                "seed": int(self.seed), "params": {k: float(v) for k, v in self.params.as_dict().items() if k != "N"}}

    def cells(self) -> list[tuple[float, int, int]]:
        """Return (theta, N, k) of every trial, in run order."""
        return [(float(theta), int(n), k) for k in range(self.trials_per_n) for theta in self.thetas
                for n in self.n_values]


def _key(theta: float, n: int, k: int) -> str:
    return f"theta={float(theta)!r},N={int(n)},k={int(k)}"


def load_results(path: str | Path) -> tuple[dict[str, Any] | None, list[Record]]:
    """Return the header and the trial records of a results file (a torn last line is ignored)."""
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


def _append(path: Path, entry: dict[str, Any]) -> None:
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


def _open_results(path: Path, config: ProtocolConfig) -> dict[str, Record]:
    """Return the trials already in the results file by key; start the file with its header if new."""
    _repair_tail(path)
    header, records = load_results(path)
    if header is None:
        _append(path, {"type": "header", "config": config.header()})
    elif header != config.header():
        raise ValueError(f"{path} holds a run with another configuration ({json.dumps(header, sort_keys=True)}); "
                         "use another --out or the same options")
    return {r["key"]: r for r in records}


def ros_environment() -> dict[str, str]:
    """Keep DDS on this host and on a domain of this process's own (unless the caller chose one)."""
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    return {k: os.environ[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}


def run_protocol(config: ProtocolConfig, client: TrialClient | None = None,
                 progress: Callable[[str], None] | None = None, ready_timeout: float = 180.0) -> list[Record]:
    """Run every trial not yet in ``OUT/trials.jsonl`` and return all the run's trial records.

    ``client``: a connected ``TrialClient`` of a graph already up on ``config.world`` and
    ``config.backend``; without one, a graph is brought up (and down) here, only if a trial is left.
    ``ready_timeout``: s to wait for a graph brought up here.
    """
    config.validate()
    say = progress or (lambda line: None)
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / RESULTS_FILE
    done = _open_results(path, config)
    wanted = config.cells()
    todo = [cell for cell in wanted if _key(*cell) not in done]
    say(f"real protocol: {len(wanted)} trials ({len(config.n_values)} N values x {config.trials_per_n} trials x "
        f"{len(config.thetas)} thetas), {len(wanted) - len(todo)} already in {path}, {len(todo)} to run")
    if todo:
        graph = None
        if client is None:
            graph, client = _bring_up(config, out, ready_timeout, say)
        try:
            _run_cells(config, client, todo, path, done, say)
        finally:
            if graph is not None:
                client.close()
                graph.stop()
    return [done[_key(*cell)] for cell in wanted if _key(*cell) in done]


def _bring_up(config: ProtocolConfig, out: Path, ready_timeout: float,
              say: Callable[[str], None]) -> tuple[Graph, TrialClient]:
    """Start the graph (logs in ``OUT/logs``) and return it with a client that found every robot."""
    from flock_bringup.graph import Graph, GraphConfig
    from trial_manager.client import TrialClient

    started = time.monotonic()
    env = ros_environment()
    graph = Graph(GraphConfig(world=config.world, backend=config.backend, log_dir=str(out / "logs"),
                              sensing=config.sensing)).start()
    client = None
    try:
        client = TrialClient(timeout=60.0)
        client.wait_ready(load_world(config.world).robots, timeout=ready_timeout)
    except BaseException:
        if client is not None:
            client.close()
        graph.stop()
        raise
    say(f"graph up ({config.backend}, {config.world}, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}) "
        f"in {time.monotonic() - started:.1f} s")
    return graph, client


def _run_cells(config: ProtocolConfig, client: TrialClient, todo: list[tuple[float, int, int]], path: Path,
               done: dict[str, Record], say: Callable[[str], None]) -> None:
    """Run the trials ``todo``, appending each record to the results file as soon as it is done."""
    for index, (theta, n, k) in enumerate(todo, 1):
        seed = config.seed + k
        outcome = _run_trial(client, theta, seed, config.timeout, config.params.replace(N=float(n)))
        key = _key(theta, n, k)
        record = {"type": "trial", "key": key, "theta": theta, "N": n, "k": k, "seed": seed,
                  "T": outcome.T, "D": outcome.D, "I": outcome.I, "C": outcome.C,
                  "completed": bool(outcome.completed), "failures": int(outcome.failures),
                  "sensing": outcome.pose_source, "true_C": outcome.true_C,
                  "id_switches": (outcome.tracking or {}).get("id_switches"),
                  "wall_s": round(outcome.wall_s, 3), "finished_at": time.time()}
        _append(path, record)
        done[key] = record
        say(f"[{index}/{len(todo)}] theta={theta:g} N={n} k={k} seed={seed}: C={outcome.C:.3f} "
            f"T={outcome.T:.1f} s {'completed' if outcome.completed else 'timeout'} "
            f"failures={outcome.failures} ({outcome.wall_s:.1f} s wall)")


def _run_trial(client: TrialClient, theta: float, seed: int, timeout: float, params: LDParams,
               tries: int = 20) -> TrialOutcome:
    """Run one trial; retried while the manager reports a not-yet-discovered service (no result was made).

    A guard for loaded machines: the trial manager waits up to 10 s for an LD node's parameter
    service to be discovered and otherwise aborts the goal (``... is not available``).
    """
    from trial_manager.client import TrialRejected

    for attempt in range(tries):
        try:
            return client.run_trial(world="", theta=theta, seed=seed, timeout=timeout, params=params)
        except TrialRejected as error:
            if "is not available" not in str(error) or attempt == tries - 1:
                raise
            time.sleep(1.0)
    raise AssertionError("unreachable")


def format_anova(rows: list[dict[str, Any]]) -> str:
    """Return a Markdown table of the ANOVA rows (``protocol_analysis.analyse``)."""
    lines = ["| comparison | trials | mean C (a) | mean C (b) | F | p | p < .01 |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        sig = {True: "yes", False: "no", None: "n/a"}[r["significant"]]
        lines.append(f"| {r['comparison']} | {r['n_a']} vs {r['n_b']} | {r['mean_C_a']:.3f} | {r['mean_C_b']:.3f} | "
                     f"{r['F']:.3f} | {p_text(r['p'])} | {sig} |")
    return "\n".join(lines)


def summary_table(records: list[Record]) -> str:
    """Return a Markdown table per condition and N: trials, mean and std of -C, completion, failures."""
    lines = ["| condition | N | trials | mean -C | std -C | completion | mean failures |",
             "|---|---|---|---|---|---|---|"]
    for theta in sorted({r["theta"] for r in records}):
        for n in sorted({r["N"] for r in records}):
            cell = [r for r in records if r["theta"] == theta and r["N"] == n]
            if not cell:
                continue
            perf = -np.array([r["C"] for r in cell])
            std = float(perf.std(ddof=1)) if len(perf) > 1 else 0.0
            lines.append(f"| {condition_name(theta)} | {n} | {len(cell)} | {perf.mean():.3f} | {std:.3f} | "
                         f"{np.mean([r['completed'] for r in cell]):.0%} | "
                         f"{np.mean([r['failures'] for r in cell]):.1f} |")
    return "\n".join(lines)


def finish(config: ProtocolConfig, records: list[Record]) -> tuple[list[dict[str, Any]], Path]:
    """Write the ANOVA (JSON) and the figure next to the results; return the rows and the figure's path."""
    rows = analyse(records)
    out = Path(config.out)
    (out / ANOVA_FILE).write_text(json.dumps(rows, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    counts: dict[tuple[float, int], int] = {}
    for r in records:
        counts[(r["theta"], r["N"])] = counts.get((r["theta"], r["N"]), 0) + 1
    per_cell = sorted(set(counts.values()))
    title = (f"{config.world} world, {config.backend}, {config.timeout:g} s trials, "
             f"{'/'.join(map(str, per_cell))} trials per point")
    figure = plot(records, out / FIGURE_FILE, title)
    return rows, figure
