"""Markdown of the findings study (issue 14): verdict tables, curve tests, profiles."""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from flocking_core.optimize.analysis import fmt, table

from .findings_profiles import VARIANTS, WEIGHTS, optimum
from .findings_stats import mean_ci

__all__ = ["verdict_lines", "curve_lines", "profile_table", "race_table"]


def _yes(b: bool) -> str:
    return "**held**" if b else "**not held**"


def _ci(pair: dict[str, Any]) -> str:
    lo, hi = pair["ci"]
    return f"{fmt(pair['diff'], 3)} [{fmt(lo, 3)}, {fmt(hi, 3)}]"


def verdict_lines(res: dict[str, Any]) -> list[str]:
    """Return the table of findings: statement, test, figures (difference, 95 % CI, p, power), verdict."""
    n = min(res["runs_per_condition"].values())
    o, rows = res["order"], []
    figs = "; ".join(f"{k}: {_ci(v)}, p={v['p']:.2g}, power {fmt(v['power_n'], 2)} (30 runs: "
                     f"{fmt(v['power_30'], 2)})" for k, v in o["pairs"].items())
    rows.append(["Obs1NF > Obs1F > Obs2NF > Obs2F after optimisation", "settled performance -C (cycles 4-10), "
                 "one-way ANOVA per adjacent pair", figs, _yes(o["held"]) + ("" if o["all_significant"]
                                                                            else " (order; not every gap p < .01)")])
    c = res["convergence"]["first_settled_cycle"]
    rows.append(["stable after 4 cycles", "first cycle c with no difference (ANOVA p >= .01) over cycles c..10",
                 ", ".join(f"{k}: {v}" for k, v in c.items()), _yes(res["convergence"]["held"])])
    t = res["not_trapped"]["per_condition"]
    rows.append(["the 1-D search is not trapped in local minima", "runs with settled cost > 2 x the median",
                 ", ".join(f"{k}: {v['trapped_runs'] or 'none'} (worst {fmt(v['worst_cost'], 3)}, median "
                           f"{fmt(v['median_cost'], 3)})" for k, v in t.items()), _yes(res["not_trapped"]["held"])])
    s = res["obs2_smaller_n"]
    rows.append(["Obs2 prefers smaller N", "mean chosen N per run (cycles 4-10), Obs2 runs vs Obs1 runs, ANOVA",
                 f"Obs2 - Obs1: {_ci(s)}, p={s['p']:.2g}, power {fmt(s['power_n'], 2)} (30 runs: "
                 f"{fmt(s['power_30'], 2)}), 80 %-power difference "
                 f"{fmt(s['mdd_80'], 2)}", _yes(s["held"])])
    a = res["obs1_vs_obs2_curves"]
    counts = "; ".join(f"{p}: " + "/".join(str(len(v["significant"])) for v in d.values())
                       for p, d in a["per_param"].items())
    rows.append(["frequency curves of Obs1 differ from Obs2", "pointwise ANOVA p < .01, > 1 point, Obs1NF-Obs2NF "
                 "and Obs1F-Obs2F", f"significant points (NF/F pair): {counts}",
                 f"strict (one parameter, both pairs): {_yes(a['held'])}; each pair some parameter: "
                 f"{_yes(a['held_per_pair'])}"])
    w = res["obs1_f_vs_nf_same"]["per_param"]
    rows.append(["Obs1 curves do not differ between F and NF", "pointwise ANOVA, Obs1NF-Obs1F",
                 "; ".join(f"{p}: {len(next(iter(d.values()))['significant'])}" for p, d in w.items()),
                 _yes(res["obs1_f_vs_nf_same"]["held"])])
    f = res["obs2_failures_raise_p"]
    cv, mp = f["curves"], f["mean_p"]
    rows.append(["Obs2: failures make a high P optimal", "pointwise ANOVA of the P curves Obs2NF-Obs2F; mean chosen P",
                 f"significant points {len(cv['significant'])}/7 (criterion power {fmt(cv['power_n'], 2)}, at 30 runs "
                 f"{fmt(cv['power_30'], 2)}); mean P F - NF {_ci(mp)}, p={mp['p']:.2g}", _yes(f["held"])])
    head = ["finding (Section IV-A)", "test", "figures", "verdict"]
    return [f"Fewest runs in a condition: {n}.", ""] + table(head, rows)


def curve_lines(res: dict[str, Any]) -> list[str]:
    """Return per parameter and pair the curve test: significant points, largest effect, power, detectable size."""
    rows = []
    blocks = [res["obs1_vs_obs2_curves"]["per_param"], res["obs1_f_vs_nf_same"]["per_param"]]
    for block in blocks:
        for p, d in block.items():
            for pair, v in d.items():
                lo, hi = v["max_ci"]
                rows.append([p, pair, len(v["significant"]), fmt(v["max_point"], 3),
                             f"{fmt(v['max_diff'], 2)} [{fmt(lo, 2)}, {fmt(hi, 2)}]", fmt(v["max_f"], 2),
                             fmt(v["power_n"], 2), fmt(v["power_30"], 2), fmt(v["mdd_80"], 2)])
    v = res["obs2_failures_raise_p"]["curves"]
    lo, hi = v["max_ci"]
    rows.append(["P", "Obs2NF vs Obs2F", len(v["significant"]), fmt(v["max_point"], 3),
                 f"{fmt(v['max_diff'], 2)} [{fmt(lo, 2)}, {fmt(hi, 2)}]", fmt(v["max_f"], 2), fmt(v["power_n"], 2),
                 fmt(v["power_30"], 2), fmt(v["mdd_80"], 2)])
    return table(["param", "pair", "significant points", "largest-effect point", "frequency difference there "
                  "[95 % CI]", "Cohen's f", "power of '> 1 point' (these runs)", "same, 30 runs",
                  "frequency difference one point detects (80 %)"], rows)


def profile_table(rows: Sequence[dict[str, Any]], pairs: Sequence[tuple[str, str]],
                  grids: Mapping[str, Sequence[float]]) -> list[str]:
    """Return, per pair of profiles (NF label, F label) and cost weights, the optimum's shift F - NF."""
    by: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by.setdefault(r["label"], []).append(r)
    out = []
    for a, b in pairs:
        if a not in by or b not in by:
            continue
        param = VARIANTS[a][0]
        grid = np.asarray(grids[param])
        n_sets = 1 + max(r["set"] for r in by[a])
        for wname, w in WEIGHTS.items():
            ia, ma = optimum(by[a], n_sets, grid.size, w)
            ib, mb = optimum(by[b], n_sets, grid.size, w)
            d, lo, hi = mean_ci(grid[ib] - grid[ia])
            out.append([f"{a} -> {b}", wname, fmt(float(grid[ia].mean()), 3), fmt(float(grid[ib].mean()), 3),
                        f"{fmt(d, 2)} [{fmt(lo, 2)}, {fmt(hi, 2)}]",
                        fmt(float(grid[int(np.argmin(ma.mean(0)))]), 3),
                        fmt(float(grid[int(np.argmin(mb.mean(0)))]), 3),
                        fmt(float(np.mean([r["completed"] for r in by[a]])), 2),
                        fmt(float(np.mean([r["completed"] for r in by[b]])), 2)])
    return table(["profiles", "cost weights", "mean best value (first)", "mean best value (second)",
                  "shift [95 % CI] over sets", "best of the mean curve (first)", "(second)",
                  "completed (first)", "(second)"], out)


def race_table(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Return per eta rule the races' chosen values without and with failures, the shift, trials and cap hits."""
    out = []
    for rule in sorted({r["rule"] for r in rows}, key=["literal", "tukey", "intent"].index):
        by = {th: sorted((r for r in rows if r["rule"] == rule and r["theta"] == th), key=lambda r: r["set"])
              for th in sorted({r["theta"] for r in rows})}
        nf, f = by[min(by)], by[max(by)]
        d, lo, hi = mean_ci(np.array([b["chosen"] - a["chosen"] for a, b in zip(nf, f)]))
        out.append([rule, fmt(float(np.mean([r["chosen"] for r in nf])), 3),
                    fmt(float(np.mean([r["chosen"] for r in f])), 3), f"{fmt(d, 2)} [{fmt(lo, 2)}, {fmt(hi, 2)}]",
                    fmt(float(np.mean([r["trials"] for r in nf + f])), 4),
                    f"{sum(r['cap_hit'] for r in nf + f)}/{len(nf + f)}"])
    return table(["eta rule", "mean chosen value, NF", "F", "shift F - NF [95 % CI]", "trials per race",
                  "races at the cap"], out)
