"""Fidelity study: the embodied ``pybullet`` backend against the ``batch`` engine.

Same worlds, LD parameters (``LDParams.default()``), seeds, failure rate and timeout on both: the
batch trials run in the batch engine (``BatchEngine``), the pybullet trials cycle by cycle through
``run_stepped_trial(..., backend="pybullet")`` (the same LD law, sensors and task rules), spread over
worker processes. The report (``docs/FIDELITY.md`` by default) gives per world and backend the mean
cost, its standard deviation, the completion rate and the mean T, a two-sample KS test on the cost
distributions and the relative difference of the means (target: within 10 %).

    flock study fidelity --trials 200 --worlds obs1 obs2 --theta 0 --processes 2
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from flocking_core.ld.params import LDParams
from flocking_core.trial.engine import BatchEngine
from flocking_core.trial.spec import TrialSpec

TARGET = 0.10  # relative difference of the mean costs
_OPTIONS: dict[str, Any] = {}

Row = dict[str, Any]  # one trial: world, seed, theta, C, T (s), D (m), I (m), completed, failures


def _init_worker(options: dict) -> None:
    """Worker start: remember the pybullet backend options."""
    global _OPTIONS
    _OPTIONS = dict(options)


def _pybullet_trial(job: tuple[str, int, float, float]) -> Row:
    """Run one (world, seed, theta, timeout s) trial on the pybullet backend, stepped like the graph."""
    from flocking_core.trial.stepper import run_stepped_trial

    world, seed, theta, timeout = job
    start = time.process_time()
    result = run_stepped_trial(TrialSpec(params=LDParams.default(), theta=theta, seed=seed, timeout=timeout), world,
                               backend="pybullet", backend_options=_OPTIONS)
    return {"world": world, "seed": seed, "theta": theta, "C": result.C, "T": result.T, "D": result.D,
            "I": result.I, "completed": result.completed, "failures": result.failures,
            "cpu_s": time.process_time() - start}


def run_batch(world: str, seeds: list[int], theta: float, timeout: float, threads: int) -> list[Row]:
    """Run the trials of ``seeds`` on the batch engine (``timeout`` in s of simulated time)."""
    engine = BatchEngine(world, threads=threads)
    results = engine.run([TrialSpec(params=LDParams.default(), theta=theta, seed=s, timeout=timeout) for s in seeds])
    return [{"world": world, "seed": s, "theta": theta, "C": r.C, "T": r.T, "D": r.D, "I": r.I,
             "completed": r.completed, "failures": r.failures} for s, r in zip(seeds, results)]


def run_pybullet(jobs: list[tuple[str, int, float, float]], processes: int, options: dict[str, Any],
                 progress: bool = True) -> list[Row]:
    """Run (world, seed, theta, timeout s) jobs on the pybullet backend over worker processes, in order."""
    # Longest first (obs2 trials mostly run to the timeout) so that the processes finish together.
    order = sorted(range(len(jobs)), key=lambda k: jobs[k][0] != "obs2")
    out: list[Row | None] = [None] * len(jobs)
    with ProcessPoolExecutor(max_workers=processes, initializer=_init_worker, initargs=(options,)) as pool:
        futures = {pool.submit(_pybullet_trial, jobs[k]): k for k in order}
        done = 0
        from concurrent.futures import as_completed

        for future in as_completed(futures):
            out[futures[future]] = future.result()
            done += 1
            if progress and (done % 20 == 0 or done == len(jobs)):
                print(f"  pybullet trials done: {done}/{len(jobs)}", file=sys.stderr, flush=True)
    return out  # type: ignore[return-value]


def summarise(rows: list[Row]) -> dict[str, Any]:
    """Return the number of trials, mean and std of C, completion rate and the means of T, D, I, failures."""
    cost = np.array([r["C"] for r in rows])
    return {"n": len(rows), "mean_C": float(cost.mean()),
            "std_C": float(cost.std(ddof=1)) if len(rows) > 1 else 0.0,
            "completion": float(np.mean([r["completed"] for r in rows])),
            "mean_T": float(np.mean([r["T"] for r in rows])),
            "mean_D": float(np.mean([r["D"] for r in rows])), "mean_I": float(np.mean([r["I"] for r in rows])),
            "mean_failures": float(np.mean([r["failures"] for r in rows]))}


def compare(batch: list[Row], bullet: list[Row]) -> dict[str, Any]:
    """Compare the costs of the same trials on both backends: KS test, relative difference of the means."""
    from scipy.stats import ks_2samp

    a = np.array([r["C"] for r in batch])
    b = np.array([r["C"] for r in bullet])
    ks = ks_2samp(a, b)
    rel = (b.mean() - a.mean()) / a.mean()
    same_outcome = float(np.mean([x["completed"] == y["completed"] for x, y in zip(batch, bullet)]))
    corr = float(np.corrcoef(a, b)[0, 1]) if a.std() > 0 and b.std() > 0 else math.nan
    return {"ks_statistic": float(ks.statistic), "ks_pvalue": float(ks.pvalue), "rel_diff_mean": float(rel),
            "within_target": bool(abs(rel) <= TARGET), "paired_corr": corr, "same_completion": same_outcome}


def write_report(path: Path, study: dict[str, Any]) -> None:
    """Write the study's Markdown tables to ``path`` (inside its ``<!-- study -->`` block if it has one)."""
    cfg = study["config"]
    lines = [
        "# Fidelity: the pybullet backend against the batch engine",
        "",
        "Written by `flock study fidelity` (" + " ".join(cfg["argv"]) + ").",
        "",
        f"Same LD parameters (`LDParams.default()`), seeds 0..{cfg['trials'] - 1}, timeout {cfg['timeout']:g} s "
        f"(the task default, on both backends) and failure rate theta as listed, on both backends. "
        f"batch: `BatchEngine`; pybullet: `run_stepped_trial(..., backend=\"pybullet\")` with "
        f"`PybulletBackend(**{cfg['pybullet_options']})`, over {cfg['processes']} processes.",
        "",
        "| world | theta | backend | trials | mean C | std C | completion | mean T (s) | mean D (m) | mean I (m) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for cond in study["conditions"]:
        for backend in ("batch", "pybullet"):
            s = cond[backend]
            lines.append(f"| {cond['world']} | {cond['theta']:g} | {backend} | {s['n']} | {s['mean_C']:.3f} | "
                         f"{s['std_C']:.3f} | {100 * s['completion']:.1f} % | {s['mean_T']:.1f} | "
                         f"{s['mean_D']:.2f} | {s['mean_I']:.3f} |")
    lines += ["", "| world | theta | rel. diff. of mean C (pybullet - batch) / batch | KS statistic | KS p-value | "
              "paired corr. of C | same completion outcome | within 10 % |", "|---|---|---|---|---|---|---|---|"]
    for cond in study["conditions"]:
        k = cond["comparison"]
        lines.append(f"| {cond['world']} | {cond['theta']:g} | {100 * k['rel_diff_mean']:+.1f} % | "
                     f"{k['ks_statistic']:.3f} | {k['ks_pvalue']:.3g} | {k['paired_corr']:.2f} | "
                     f"{100 * k['same_completion']:.0f} % | "
                     f"{'yes' if k['within_target'] else 'NO'} |")
    t = study["timing"]
    lines += ["", f"Wall time: batch {t['batch_wall_s']:.0f} s, pybullet {t['pybullet_wall_s']:.0f} s "
              f"({cfg['processes']} processes; {t['pybullet_cpu_s']:.0f} CPU s in the trials, "
              f"{t['pybullet_cycles']} sensory cycles: {t['pybullet_cycles_per_cpu_s']:.0f} cycles per CPU second "
              f"including the LD controllers and sensor emulation).", ""]
    if study.get("notes"):
        lines += [study["notes"], ""]
    text = "\n".join(lines)
    if path.exists() and "<!-- study -->" in path.read_text():
        # Keep hand-written sections (model description, findings) outside the generated block.
        head, _, rest = path.read_text().partition("<!-- study -->")
        _, _, tail = rest.partition("<!-- /study -->")
        text = head + "<!-- study -->\n" + "\n".join(lines[2:]) + "\n<!-- /study -->" + tail
    path.write_text(text)


def main(argv: list[str] | None = None) -> int:
    """Run the study (``flock study fidelity --help``); 0 when every world is within target."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="flock study fidelity", description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=200, help="trials per world, theta and backend (default 200)")
    parser.add_argument("--worlds", nargs="+", default=["obs1", "obs2"])
    parser.add_argument("--theta", type=float, nargs="+", default=[0.0],
                        help="failure rates (default 0; the F condition is flocking_core.trial.task.F_DEFAULT_THETA)")
    parser.add_argument("--timeout", type=float, default=600.0, help="s of simulated time, same on both backends")
    parser.add_argument("--processes", type=int, default=2, help="worker processes for the pybullet trials")
    parser.add_argument("--seed-offset", type=int, default=0)
    parser.add_argument("--physics-hz", type=float, default=240.0)
    parser.add_argument("--friction", type=float, default=0.0, help="contact friction coefficient in Bullet")
    parser.add_argument("--ir-cast-range", type=float, default=None,
                        help="IR ray length (m); default the trigger distance: the LD law ignores readings beyond it")
    parser.add_argument("--out", default="docs/FIDELITY.md")
    parser.add_argument("--json", default=None, help="also write every trial's result to this JSON file")
    args = parser.parse_args(argv)
    if args.trials < 2:
        parser.error("--trials must be at least 2")
    from flocking_core.world.layout import load_robot

    robot = load_robot()
    options = {"physics_hz": args.physics_hz, "contact_friction": args.friction,
               "ir_cast_range": args.ir_cast_range if args.ir_cast_range is not None else robot.ir_trigger}
    seeds = list(range(args.seed_offset, args.seed_offset + args.trials))
    conditions = [(w, th) for w in args.worlds for th in args.theta]

    start = time.time()
    batch = {(w, th): run_batch(w, seeds, th, args.timeout, threads=args.processes) for w, th in conditions}
    batch_wall = time.time() - start
    print(f"batch: {batch_wall:.1f} s", file=sys.stderr, flush=True)

    jobs = [(w, s, th, args.timeout) for w, th in conditions for s in seeds]
    start = time.time()
    rows = run_pybullet(jobs, args.processes, options)
    bullet_wall = time.time() - start
    print(f"pybullet: {bullet_wall:.1f} s", file=sys.stderr, flush=True)

    study: dict[str, Any] = {"config": {"argv": ["flock study fidelity", *argv], "trials": args.trials,
                        "timeout": args.timeout, "processes": args.processes, "pybullet_options": options},
             "conditions": [], "timing": {}}
    for w, th in conditions:
        mine = [r for r in rows if r["world"] == w and r["theta"] == th]
        mine.sort(key=lambda r: r["seed"])
        study["conditions"].append({"world": w, "theta": th, "batch": summarise(batch[(w, th)]),
                                    "pybullet": summarise(mine), "comparison": compare(batch[(w, th)], mine)})
    cpu = sum(r["cpu_s"] for r in rows)
    cycles = int(round(sum(r["T"] for r in rows) / 0.1))
    study["timing"] = {"batch_wall_s": batch_wall, "pybullet_wall_s": bullet_wall, "pybullet_cpu_s": cpu,
                       "pybullet_cycles": cycles, "pybullet_cycles_per_cpu_s": cycles / cpu if cpu > 0 else math.nan}
    write_report(Path(args.out), study)
    if args.json:
        Path(args.json).write_text(json.dumps({"study": study, "batch": batch_rows(batch), "pybullet": rows}, indent=1))
    for cond in study["conditions"]:
        k = cond["comparison"]
        print(f"{cond['world']} theta={cond['theta']:g}: batch {cond['batch']['mean_C']:.3f}, pybullet "
              f"{cond['pybullet']['mean_C']:.3f}, rel {100 * k['rel_diff_mean']:+.1f} %, KS p={k['ks_pvalue']:.3g}")
    return 0 if all(c["comparison"]["within_target"] for c in study["conditions"]) else 1


def batch_rows(batch: dict[tuple[str, float], list[Row]]) -> list[Row]:
    """Return the batch trials of every condition in one list."""
    return [row for rows in batch.values() for row in rows]


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    raise SystemExit(main())
