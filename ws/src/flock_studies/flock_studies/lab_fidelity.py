"""Fidelity of the lab loop: trials with the camera tracker in the loop against simulator sensing.

The same trials (world, seed, theta, default LD parameters, pybullet-free ``batch`` physics) run
through the ROS graph in lockstep twice: with ``--sensing sim`` (the simulator's ground-truth sensing)
and ``--sensing tracker`` (the synthetic overhead camera renders each cycle's 1080p frame with
position-only markers, the tracker senses for every robot and publishes the poses the trial is
scored from). One graph per (world, source) stays up; trials go seed by seed over every condition so
that a study cut short still compares the same seeds. Rows are appended to ``--rows`` (JSON lines,
resumable: rows already there are skipped). The report (a block of ``docs/FIDELITY.md``) gives per
condition the mean cost of each source, the relative difference (target within 5 %), the two-sample
KS test, the tracker's ID switches (against the simulator's ground truth) and lost tracks, the cost
the tracker trials would have had from ground truth, and the wall time per trial.

    flock study lab-fidelity --trials 50 --worlds obs1 obs2
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np

from flocking_core.trial.task import F_DEFAULT_THETA
from flocking_ros.sensing_mode import SENSING_MODES

TARGET = 0.05  # relative difference of the mean costs
SOURCES = SENSING_MODES  # each world is run with each sensing mode
Row = dict[str, Any]


def _key(row: Row) -> tuple[str, str, float, int]:
    return row["world"], row["source"], float(row["theta"]), int(row["seed"])


def load_rows(path: Path) -> list[Row]:
    """Return the rows recorded so far (none when the file does not exist)."""
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _row(world: str, source: str, theta: float, seed: int, outcome: Any) -> Row:
    tracking = outcome.tracking or {}
    return {"world": world, "source": source, "theta": theta, "seed": seed, "C": outcome.C, "T": outcome.T,
            "D": outcome.D, "I": outcome.I, "completed": outcome.completed, "failures": outcome.failures,
            "true_C": outcome.true_C, "wall_s": outcome.wall_s, "pose_source": outcome.pose_source,
            "id_switches": tracking.get("id_switches"), "tracks_lost": tracking.get("tracks_lost"),
            "position_rmse_mm": tracking.get("position_rmse_mm")}


def run_study(worlds: list[str], thetas: list[float], trials: int, first_seed: int, rows_path: Path,
              domain: int, timeout: float) -> None:
    """Run every missing (world, source, theta, seed) trial, appending each row to ``rows_path`` at once."""
    from flock_bringup.graph import Graph, GraphConfig
    from trial_manager.client import TrialClient

    done = {_key(r) for r in load_rows(rows_path)}
    with ExitStack() as stack:
        clients: dict[tuple[str, str], TrialClient] = {}
        for index, (world, source) in enumerate((w, s) for w in worlds for s in SOURCES):
            os.environ["ROS_DOMAIN_ID"] = str(domain + index)
            log_dir = Path(rows_path.parent / "logs" / f"{world}_{source}")
            log_dir.mkdir(parents=True, exist_ok=True)
            stack.enter_context(Graph(GraphConfig(world=world, sensing=source, log_dir=str(log_dir))))
            client = stack.enter_context(TrialClient(timeout=60.0))
            client.wait_ready(timeout=120.0)
            clients[world, source] = client
        for seed in range(first_seed, first_seed + trials):
            for world in worlds:
                for theta in thetas:
                    for source in SOURCES:
                        if (world, source, float(theta), seed) in done:
                            continue
                        outcome = clients[world, source].run_trial(world=world, theta=theta, seed=seed,
                                                                   timeout=timeout, wall_timeout=1800.0)
                        row = _row(world, source, float(theta), seed, outcome)
                        with open(rows_path, "a", encoding="utf-8") as handle:
                            handle.write(json.dumps(row) + "\n")
                        print(json.dumps(row), flush=True)


def compare(rows: list[Row]) -> list[dict[str, Any]]:
    """Per (world, theta): both sources on the seeds both have, KS test, relative difference, tracking."""
    from scipy.stats import ks_2samp

    table = []
    for world, theta in sorted({(r["world"], float(r["theta"])) for r in rows}):
        by = {s: {r["seed"]: r for r in rows if r["world"] == world and float(r["theta"]) == theta
                  and r["source"] == s} for s in SOURCES}
        seeds = sorted(set(by["sim"]) & set(by["tracker"]))
        if len(seeds) < 2:
            continue
        sim = np.array([by["sim"][s]["C"] for s in seeds])
        trk = np.array([by["tracker"][s]["C"] for s in seeds])
        true = np.array([by["tracker"][s]["true_C"] for s in seeds], dtype=float)
        ks = ks_2samp(sim, trk)
        table.append({
            "world": world, "theta": theta, "trials": len(seeds), "sim_mean_C": float(sim.mean()),
            "tracker_mean_C": float(trk.mean()), "rel_diff": float((trk.mean() - sim.mean()) / sim.mean()),
            "ks_pvalue": float(ks.pvalue), "tracker_true_mean_C": float(np.nanmean(true)),
            "id_switches": int(sum(by["tracker"][s]["id_switches"] or 0 for s in seeds)),
            "tracks_lost": int(sum(by["tracker"][s]["tracks_lost"] or 0 for s in seeds)),
            "completion_sim": float(np.mean([by["sim"][s]["completed"] for s in seeds])),
            "completion_tracker": float(np.mean([by["tracker"][s]["completed"] for s in seeds])),
            "wall_s_sim": float(np.mean([by["sim"][s]["wall_s"] for s in seeds])),
            "wall_s_tracker": float(np.mean([by["tracker"][s]["wall_s"] for s in seeds]))})
    return table


def report(table: list[dict[str, Any]], command: str) -> str:
    """Return the Markdown block of the comparison."""
    lines = ["<!-- lab-fidelity -->", "## The lab loop: the camera tracker in the loop against simulator sensing",
             "", "Same seeds, default LD parameters, `batch` physics, lockstep through the ROS graph; the tracker "
             "trials render a 1080p frame per cycle (position-only markers) and are scored from the tracked poses. "
             f"Target: means within {TARGET:.0%}, KS test not significant (p > 0.05), zero ID switches.", "",
             f"Reproduce: `{command}`", "",
             "| condition | trials | mean C sim | mean C tracker | difference | KS p | ID switches | lost tracks "
             "| tracker trials' true C | completion sim / tracker | wall s per trial sim / tracker |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in table:
        condition = f"{row['world']} {'F' if row['theta'] > 0 else 'NF'}"
        lines.append(f"| {condition} | {row['trials']} | {row['sim_mean_C']:.3f} | {row['tracker_mean_C']:.3f} | "
                     f"{row['rel_diff']:+.1%} | {row['ks_pvalue']:.2f} | {row['id_switches']} | {row['tracks_lost']} | "
                     f"{row['tracker_true_mean_C']:.3f} | {row['completion_sim']:.2f} / {row['completion_tracker']:.2f}"
                     f" | {row['wall_s_sim']:.1f} / {row['wall_s_tracker']:.1f} |")
    lines.append("<!-- /lab-fidelity -->")
    return "\n".join(lines) + "\n"


def write_block(path: Path, block: str) -> None:
    """Put ``block`` into ``path`` in place of an earlier one (or at the end)."""
    text = path.read_text() if path.exists() else ""
    start, end = text.find("<!-- lab-fidelity -->"), text.find("<!-- /lab-fidelity -->")
    if start >= 0 and end > start:
        text = text[:start] + block + text[end + len("<!-- /lab-fidelity -->\n"):]
    else:
        text = text.rstrip("\n") + "\n\n" + block
    path.write_text(text)


def main(argv: list[str] | None = None) -> int:
    """Run (or resume) the study and write its report; status 0 when every condition meets the targets."""
    parser = argparse.ArgumentParser(prog="flock study lab-fidelity", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=50)
    parser.add_argument("--seed", type=int, default=1, help="first seed")
    parser.add_argument("--worlds", nargs="+", default=["obs1", "obs2"])
    parser.add_argument("--theta", type=float, nargs="+", default=[0.0, F_DEFAULT_THETA])
    parser.add_argument("--timeout", type=float, default=600.0, help="simulated s per trial")
    parser.add_argument("--rows", default="docs/lab_fidelity.jsonl")
    parser.add_argument("--out", default="docs/FIDELITY.md")
    parser.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "60")),
                        help="first ROS_DOMAIN_ID (one per graph)")
    parser.add_argument("--report-only", action="store_true", help="write the report from the rows recorded")
    args = parser.parse_args(argv)
    rows_path = Path(args.rows)
    rows_path.parent.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    if not args.report_only:
        run_study(args.worlds, args.theta, args.trials, args.seed, rows_path, args.domain, args.timeout)
    table = compare(load_rows(rows_path))
    command = "flock study lab-fidelity " + " ".join(argv if argv is not None else sys.argv[1:])
    write_block(Path(args.out), report(table, command))
    print(json.dumps({"conditions": table, "wall_s": time.monotonic() - started}))
    ok = all(abs(r["rel_diff"]) <= TARGET and r["ks_pvalue"] > 0.05 and r["id_switches"] == 0 for r in table)
    return 0 if ok and table else 1


if __name__ == "__main__":
    sys.exit(main())
