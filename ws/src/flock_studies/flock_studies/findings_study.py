"""The findings study's report: the paper's Section IV-A findings on stored runs, the escape race, the variants.

``write_findings`` reads a results store of the paper experiment (``flock optimize``), tests every finding for
each requested number of runs per condition, compares the trap-escape race with the paper's method on the same
seeds, summarises the cost profiles of the modelling variants, and writes ``OUT/findings.md`` (tables),
``OUT/findings.json`` (the figures behind them) and PNG figures. Issue 25 adds the trap's cost landscape and the
race that walked into it, the paper's cost against ``task.timeout_cost: distance_to_goal`` (the paper method's and
the escape race's per-run rows from their stores, or from an earlier findings.json), and variant stores (e.g. the
deep barrier); ``--report`` names the output files (``OUT/REPORT.md``, ``.json``) so that such a report does not
overwrite one made from other stores. ``flock study findings`` is its front door.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Sequence


def _findings(db: str, experiment: str, runs: Sequence[int], out: Path, data: dict[str, Any],
              tag: str = "") -> list[str]:
    """Return the Markdown of the findings per run count; figures of the N and P curves.

    ``tag`` names a second store's results (``data`` keys ``{tag}_runs_N``, figures ``findings_{tag}_P_obs2.png``) so
    that they sit beside the first store's.
    """
    from flock_studies.findings import judge_findings, load_runs
    from flock_studies.findings_figures import fig_curves
    from flock_studies.findings_report import curve_lines, verdict_lines
    from flocking_core.ld.params import DEFAULT_GRIDS

    grids = {k: tuple(v) for k, v in DEFAULT_GRIDS.items()}
    lines: list[str] = []
    groups = {}
    prefix = f"{tag}_" if tag else ""
    for n in runs:
        got = load_runs(db, experiment, n)
        groups[f"runs 0-{n - 1}"] = got
        res = judge_findings(got, grids)
        data[f"{prefix}runs_{n}"] = res
        counts = ", ".join(f"{c} {k}" for c, k in res["runs_per_condition"].items())
        lines += [f"### Up to {n} runs per condition ({counts})", ""] + verdict_lines(res)
        lines += ["Frequency-curve tests per parameter:", ""] + curve_lines(res)
    fig_curves(groups, "P", grids["P"], ("Obs2NF", "Obs2F"), out / f"findings_{prefix}P_obs2.png")
    fig_curves(groups, "N", grids["N"], ("Obs1NF", "Obs1F", "Obs2NF", "Obs2F"), out / f"findings_{prefix}N.png")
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


PROFILE_PAIRS = [("P obs2 NF", "P obs2 F"), ("P obs2 NF", "P obs2 F x4"), ("P deep NF", "P deep F"),
                 ("P near NF", "P near F"), ("P dither NF", "P dither F"), ("N obs1 NF", "N obs2 NF"),
                 ("N obs1 F", "N obs2 F"), ("P obs2 NF", "P deep NF"), ("P obs2 NF", "P near NF")]


def _profiles(paths: Sequence[str], out: Path, data: dict[str, Any]) -> list[str]:
    """Return the Markdown of the profile studies (one table a file); their figures.

    Each table's failure shifts are Holm-adjusted within the table; with several files, a second table adjusts every
    failure shift of all the files as one family.
    """
    import math

    from flock_studies.findings_figures import fig_profiles
    from flock_studies.findings_report import holm_with_gaps, profile_shifts, shift_table
    from flocking_core.ld.params import DEFAULT_GRIDS

    grids = {k: tuple(v) for k, v in DEFAULT_GRIDS.items()}
    lines: list[str] = []
    tables = []
    for path in paths:
        rows = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
        labels = sorted({r["label"] for r in rows})
        tag = "" if Path(path).name == "profiles.jsonl" else f"_{Path(path).stem}"  # the first file keeps its names
        data[f"profile_labels{tag}"] = labels
        for param in ("P", "N"):
            mine = [x for x in labels if x.startswith(param)]
            if mine:
                fig_profiles(rows, mine, grids[param], out / f"findings_profiles{tag}_{param}.png")
        shifts, pvals = profile_shifts(rows, PROFILE_PAIRS, grids)
        tables.append((Path(path).name, shifts, pvals))
        lines += [f"## Cost profiles of the modelling variants ({Path(path).name})", ""]
        lines += shift_table([list(r) for r in shifts], pvals, holm_with_gaps(pvals),
                             sum(not math.isnan(p) for p in pvals))
    if len(tables) > 1:
        every = [p for _, _, pvals in tables for p in pvals]
        adjusted = iter(holm_with_gaps(every))
        family = sum(not math.isnan(p) for p in every)
        lines += ["", f"## Failure shifts of all {len(tables)} profile files, Holm-adjusted as one family", ""]
        rows_all, p_all, adj_all = [], [], []
        joint: dict[str, list[dict[str, Any]]] = {}
        for name, shifts, pvals in tables:
            for row, p in zip(shifts, pvals):
                adj = next(adjusted)
                if not math.isnan(p):
                    rows_all.append([f"{row[0]} ({name})"] + row[1:])
                    p_all.append(p)
                    adj_all.append(adj)
                    joint.setdefault(name, []).append({"pair": row[0], "weights": row[1], "p": p, "holm": adj})
        data["profile_shifts_joint_holm"] = joint
        lines += shift_table(rows_all, p_all, adj_all, family)
    return lines


def _variant(db: str, experiment: str, data: dict[str, Any]) -> list[str]:
    """Return the Markdown of the Obs2 findings in a variant experiment."""
    from flock_studies.findings import judge_obs2, load_runs
    from flocking_core.ld.params import DEFAULT_GRIDS
    from flocking_core.optimize.analysis import fmt

    res = judge_obs2(load_runs(db, experiment, 1000), {k: tuple(v) for k, v in DEFAULT_GRIDS.items()})
    data[f"variant_{experiment}"] = res
    o, pc, mp, eq = res["order"], res["p_curves"], res["mean_p"], res["mean_p"]["tost"]
    return [f"## Variant experiment {experiment} (Obs2 only)", "",
            f"Runs: {res['runs']}; optimisation trials per run: " + ", ".join(f"{c} {fmt(v, 5)}" for c, v in
                                                                         res["trials"].items()) +
            f"; races at the cap: {res['cap_hits']}.",
            f"Obs2NF - Obs2F settled performance: {fmt(o['diff'], 3)} [{fmt(o['ci'][0], 3)}, {fmt(o['ci'][1], 3)}], "
            f"p={o['p']:.2g}. Trapped runs: " + ", ".join(f"{c}: {v['trapped_runs'] or 'none'}" for c, v in
                                                          res["trapped"]["per_condition"].items()) + ".",
            f"P curves Obs2NF vs Obs2F: significant points {pc['significant']}; mean chosen P F - NF "
            f"{fmt(mp['diff'], 3)} [{fmt(mp['ci'][0], 3)}, {fmt(mp['ci'][1], 3)}], p={mp['p']:.2g} (TOST within "
            f"+-{fmt(eq['margin'], 2)}: p={eq['p']:.2g}, no shift larger than {fmt(eq['bound'], 2)}); "
            f"failures raise P: {'held' if res['failures_raise_p'] else 'not held'}.",
            "Stable from cycle (repeated-measures ANOVA over the runs, p >= .01): " +
            ", ".join(f"{c} {v}" for c, v in res["convergence"].items()) + ".", ""]


def _trap(args: argparse.Namespace, data: dict[str, Any]) -> list[str]:
    """Return the Markdown of the trap's landscape (``--trap``) and of the race that chose it (``--trap-db``)."""
    from flock_studies.findings_trap import first_race, trap_lines

    land = json.loads(Path(args.trap).read_text()) if args.trap else None
    race = first_race(args.trap_db, args.experiment, "Obs2F", args.trap_run) if args.trap_db else None
    data["trap"] = {"landscape": land, "first_race": race}
    if land is None:
        return []
    return ["## Why the paper's race traps (Obs2F)", ""] + trap_lines(land, race) + [""]


def _timeout_cost(args: argparse.Namespace, data: dict[str, Any]) -> list[str]:
    """Return the Markdown comparing ``task.timeout_cost: distance_to_goal`` with the paper's cost (and escape)."""
    from flock_studies.findings_timeout import (
        compare_costs,
        convergence,
        cycle_costs,
        paper_cost_rows,
        rows_from_json,
        timeout_lines,
    )
    from flocking_core.optimize.analysis import fmt

    db, name = args.timeout_db
    methods = rows_from_json(args.earlier, "Obs2F") if args.earlier else {}
    if args.db:
        methods["paper"] = paper_cost_rows(args.db, args.experiment, "Obs2F")
    if args.escape_db:
        methods["escape"] = paper_cost_rows(args.escape_db, args.escape_experiment, "Obs2F")
    methods["distance_to_goal"] = paper_cost_rows(db, name, "Obs2F")
    cmp = compare_costs(methods)
    conv = convergence(cycle_costs(db, name, "Obs2F"))
    data["timeout_cost_Obs2F"] = {**cmp, "convergence": conv}
    return ["## A cost that does not reward standing still (task.timeout_cost: distance_to_goal)", ""] + \
        timeout_lines(cmp, "Obs2F") + [
            f"Convergence of the distance_to_goal runs ({conv['runs']} runs, the paper's cost per cycle "
            f"{', '.join(fmt(x, 3) for x in conv['mean_cost_per_cycle'])}): stable from cycle "
            f"{conv['first_settled_rm']} by the repeated-measures ANOVA (runs paired across cycles, Greenhouse-"
            f"Geisser, p >= .01), from cycle {conv['first_settled_oneway']} by the one-way ANOVA.", ""]


def write_findings(args: argparse.Namespace) -> int:
    """Write the findings report of the ``flock study findings`` options ``args``; return 0."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data: dict[str, Any] = {}
    lines = ["## Findings (generated by flock study findings)", ""]
    if args.db and not args.timeout_db:
        lines += _findings(args.db, args.experiment, args.runs, out, data)
    lines += _trap(args, data)
    if args.timeout_db:
        lines += _timeout_cost(args, data)
    if getattr(args, "retest", None):
        db, name = args.retest
        lines += [f"## The findings re-tested on runs that are not trapped ({name})", ""]
        lines += _findings(db, name, args.runs, out, data, tag="retest")
    elif args.escape_db:
        lines += ["## Trap-escape race against the paper's method", ""]
        lines += _escape(args.db, args.experiment, args.escape_db, args.escape_experiment, out, data)
    profiles = [path for path in args.profiles or [] if Path(path).exists()]
    if profiles:
        lines += _profiles(profiles, out, data)
    if args.races and Path(args.races).exists():
        from flock_studies.findings_report import race_table

        rows = json.loads(Path(args.races).read_text())
        data["races"] = rows
        lines += ["## The eta-rule readings at the race level (P at the Obs2NF final sets)", ""] + race_table(rows)
    for db, name in args.variant or []:
        lines += _variant(db, name, data)
    report = getattr(args, "report", "findings")
    (out / f"{report}.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (out / f"{report}.json").write_text(json.dumps(data, indent=1, default=float) + "\n", encoding="utf-8")
    print(f"wrote {out / f'{report}.md'}, {out / f'{report}.json'} and figures")
    return 0
