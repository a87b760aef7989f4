"""The findings study's report: the paper's Section IV-A findings on stored runs, the escape race, the variants.

``write_findings`` reads a results store of the paper experiment (``flock optimize``), tests every finding for
each requested number of runs per condition, compares the trap-escape race with the paper's method on the same
seeds, summarises the cost profiles of the modelling variants, and writes ``OUT/findings.md`` (tables),
``OUT/findings.json`` (the figures behind them) and PNG figures. ``flock study findings`` is its front door.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Sequence


def _findings(db: str, experiment: str, runs: Sequence[int], out: Path, data: dict[str, Any]) -> list[str]:
    """Return the Markdown of the findings per run count; figures of the N and P curves."""
    from flock_studies.findings import judge_findings, load_runs
    from flock_studies.findings_figures import fig_curves
    from flock_studies.findings_report import curve_lines, verdict_lines
    from flocking_core.ld.params import DEFAULT_GRIDS

    grids = {k: tuple(v) for k, v in DEFAULT_GRIDS.items()}
    lines: list[str] = []
    groups = {}
    for n in runs:
        got = load_runs(db, experiment, n)
        groups[f"runs 0-{n - 1}"] = got
        res = judge_findings(got, grids)
        data[f"runs_{n}"] = res
        counts = ", ".join(f"{c} {k}" for c, k in res["runs_per_condition"].items())
        lines += [f"### Up to {n} runs per condition ({counts})", ""] + verdict_lines(res)
        lines += ["Frequency-curve tests per parameter:", ""] + curve_lines(res)
    fig_curves(groups, "P", grids["P"], ("Obs2NF", "Obs2F"), out / "findings_P_obs2.png")
    fig_curves(groups, "N", grids["N"], ("Obs1NF", "Obs1F", "Obs2NF", "Obs2F"), out / "findings_N.png")
    return lines


def _escape(db: str, experiment: str, escape_db: str, escape_experiment: str, out: Path,
            data: dict[str, Any]) -> list[str]:
    """Return the Markdown comparing the escape race with the paper's method; its figure."""
    from flock_studies.findings import load_runs
    from flock_studies.findings_escape import compare_escape, escape_lines
    from flock_studies.findings_figures import fig_escape

    paper, esc = load_runs(db, experiment, 1000), load_runs(escape_db, escape_experiment, 1000)
    lines: list[str] = []
    for cond in ("Obs2F", "Obs1NF", "Obs2NF", "Obs1F"):
        if cond in paper and cond in esc:
            cmp = compare_escape(paper[cond], esc[cond])
            data[f"escape_{cond}"] = cmp
            lines += escape_lines(cmp, cond)
            if cond == "Obs2F":
                fig_escape(cmp, out / "findings_escape_obs2f.png")
    return lines


def _profiles(path: str, out: Path, data: dict[str, Any]) -> list[str]:
    """Return the Markdown of the profile study; its figures."""
    from flock_studies.findings_figures import fig_profiles
    from flock_studies.findings_report import profile_table
    from flocking_core.ld.params import DEFAULT_GRIDS

    rows = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    labels = sorted({r["label"] for r in rows})
    data["profile_labels"] = labels
    pairs = [("P obs2 NF", "P obs2 F"), ("P obs2 NF", "P obs2 F x4"), ("P deep NF", "P deep F"),
             ("P near NF", "P near F"), ("P dither NF", "P dither F"), ("N obs1 NF", "N obs2 NF"),
             ("N obs1 F", "N obs2 F"), ("P obs2 NF", "P deep NF"), ("P obs2 NF", "P near NF")]
    grids = {k: tuple(v) for k, v in DEFAULT_GRIDS.items()}
    fig_profiles(rows, [x for x in labels if x.startswith("P")], grids["P"], out / "findings_profiles_P.png")
    fig_profiles(rows, [x for x in labels if x.startswith("N")], grids["N"], out / "findings_profiles_N.png")
    return profile_table(rows, pairs, grids)


def _variant(db: str, experiment: str, data: dict[str, Any]) -> list[str]:
    """Return the Markdown of the Obs2 findings in a variant experiment."""
    from flock_studies.findings import judge_obs2, load_runs
    from flocking_core.ld.params import DEFAULT_GRIDS
    from flocking_core.optimize.analysis import fmt

    res = judge_obs2(load_runs(db, experiment, 1000), {k: tuple(v) for k, v in DEFAULT_GRIDS.items()})
    data[f"variant_{experiment}"] = res
    o, pc, mp = res["order"], res["p_curves"], res["mean_p"]
    return [f"## Variant experiment {experiment} (Obs2 only)", "",
            f"Runs: {res['runs']}; optimisation trials per run: " + ", ".join(f"{c} {fmt(v, 5)}" for c, v in
                                                                         res["trials"].items()) +
            f"; races at the cap: {res['cap_hits']}.",
            f"Obs2NF - Obs2F settled performance: {fmt(o['diff'], 3)} [{fmt(o['ci'][0], 3)}, {fmt(o['ci'][1], 3)}], "
            f"p={o['p']:.2g}. Trapped runs: " + ", ".join(f"{c}: {v['trapped_runs'] or 'none'}" for c, v in
                                                          res["trapped"]["per_condition"].items()) + ".",
            f"P curves Obs2NF vs Obs2F: significant points {pc['significant']}; mean chosen P F - NF "
            f"{fmt(mp['diff'], 3)} [{fmt(mp['ci'][0], 3)}, {fmt(mp['ci'][1], 3)}], p={mp['p']:.2g}; "
            f"failures raise P: {'held' if res['failures_raise_p'] else 'not held'}.", ""]


def write_findings(args: argparse.Namespace) -> int:
    """Write the findings report of the ``flock study findings`` options ``args``; return 0."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data: dict[str, Any] = {}
    lines = ["## Findings (generated by flock study findings)", ""]
    lines += _findings(args.db, args.experiment, args.runs, out, data)
    if args.escape_db:
        lines += ["## Trap-escape race against the paper's method", ""]
        lines += _escape(args.db, args.experiment, args.escape_db, args.escape_experiment, out, data)
    if args.profiles and Path(args.profiles).exists():
        lines += ["## Cost profiles of the modelling variants", ""] + _profiles(args.profiles, out, data)
    if args.races and Path(args.races).exists():
        from flock_studies.findings_report import race_table

        rows = json.loads(Path(args.races).read_text())
        data["races"] = rows
        lines += ["## The eta-rule readings at the race level (P at the Obs2NF final sets)", ""] + race_table(rows)
    if args.variant:
        lines += _variant(args.variant[0], args.variant[1], data)
    (out / "findings.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (out / "findings.json").write_text(json.dumps(data, indent=1, default=float) + "\n", encoding="utf-8")
    print(f"wrote {out / 'findings.md'}, {out / 'findings.json'} and figures")
    return 0
