"""Markdown of the findings study (issues 14, 25): verdict tables, curve tests, profiles."""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from flocking_core.optimize.analysis import fmt, table

from .findings_profiles import VARIANTS, WEIGHTS, optimum
from .findings_stats import holm, mean_ci

__all__ = ["verdict_lines", "curve_lines", "profile_table", "race_table"]


def _yes(b: bool) -> str:
    return "**held**" if b else "**not held**"


def _ci(pair: dict[str, Any]) -> str:
    lo, hi = pair["ci"]
    return f"{fmt(pair['diff'], 3)} [{fmt(lo, 3)}, {fmt(hi, 3)}]"


def _tost(t: dict[str, Any]) -> str:
    return (f"TOST within +-{fmt(t['margin'], 2)}: p={t['p']:.2g} "
            f"({'equivalent' if t['equivalent'] else 'not shown'}), no difference larger than {fmt(t['bound'], 2)}")


def verdict_lines(res: dict[str, Any]) -> list[str]:
    """Return the table of findings: statement, test, figures (difference, 95 % CI, p; TOST for the nulls), verdict."""
    n = min(res["runs_per_condition"].values())
    o, rows = res["order"], []
    figs = "; ".join(f"{k}: {_ci(v)}, p={v['p']:.2g}" for k, v in o["pairs"].items())
    rows.append(["Obs1NF > Obs1F > Obs2NF > Obs2F after optimisation", "settled performance -C (cycles 4-10), "
                 "one-way ANOVA per adjacent pair", figs, _yes(o["held"]) + ("" if o["all_significant"]
                                                                            else " (order; not every gap p < .01)")])
    cv = res["convergence"]
    rows.append(["stable after 4 cycles", "first cycle c with no difference over cycles c..10: repeated-measures "
                 "ANOVA (runs paired across cycles, Greenhouse-Geisser, p >= .01); one-way ANOVA in brackets",
                 ", ".join(f"{k}: {v} ({cv.get('first_settled_cycle_oneway', {}).get(k, '-')})"
                           for k, v in cv["first_settled_cycle"].items()), _yes(cv["held"])])
    t = res["not_trapped"]["per_condition"]
    rows.append(["the 1-D search is not trapped in local minima", "runs with settled cost > 2 x the median",
                 ", ".join(f"{k}: {v['trapped_runs'] or 'none'} (worst {fmt(v['worst_cost'], 3)}, median "
                           f"{fmt(v['median_cost'], 3)})" for k, v in t.items()), _yes(res["not_trapped"]["held"])])
    s = res["obs2_smaller_n"]
    figs = "; ".join(f"{k}: Obs2 - Obs1 mean N {_ci(v)}, p={v['p']:.2g}"
                     + (f" ({_tost(v['tost'])})" if "tost" in v else "")
                     + f"; N curve points {v['curve_points'] or 'none'}" for k, v in s["per_pair"].items())
    rows.append(["Obs2 prefers smaller N", "per pair (NF, F): mean chosen N per run (cycles 4-10), ANOVA; the "
                 "paper's curve criterion for N", figs, "; ".join(
                     f"{k}: mean {_yes(v['mean_held'])}, curves {_yes(v['curve_held'])}"
                     for k, v in s["per_pair"].items())])
    a = res["obs1_vs_obs2_curves"]
    counts = "; ".join(f"{p}: " + "/".join(str(len(v["significant"])) for v in d.values())
                       for p, d in a["per_param"].items())
    rows.append(["frequency curves of Obs1 differ from Obs2", "pointwise ANOVA p < .01, > 1 point, Obs1NF-Obs2NF "
                 "and Obs1F-Obs2F", f"significant points (NF/F pair): {counts}",
                 f"strict (one parameter, both pairs): {_yes(a['held'])}; each pair some parameter: "
                 f"{_yes(a['held_per_pair'])}"])
    w = res["obs1_f_vs_nf_same"]
    tost = w.get("tost", {})
    rows.append(["Obs1 curves do not differ between F and NF", "pointwise ANOVA, Obs1NF-Obs1F; TOST of every point",
                 "; ".join(f"{p}: {len(next(iter(d.values()))['significant'])}"
                           + (f" (bound {fmt(tost[p]['bound'], 2)})" if p in tost else "")
                           for p, d in w["per_param"].items()),
                 ("**not refuted** (no parameter with > 1 significant point)" if w["held"] else "**not held**")
                 + (f"; equivalent within +-{fmt(next(iter(tost.values()))['margin'], 2)} at every "
                                    f"point of {sum(v['equivalent'] for v in tost.values())}/{len(tost)} parameters"
                                    if tost else "")])
    f = res["obs2_failures_raise_p"]
    cv, mp = f["curves"], f["mean_p"]
    rows.append(["Obs2: failures make a high P optimal", "pointwise ANOVA of the P curves Obs2NF-Obs2F; mean chosen P",
                 f"significant points {len(cv['significant'])}/7; mean P F - NF {_ci(mp)}, p={mp['p']:.2g}"
                 + (f"; {_tost(mp['tost'])}" if "tost" in mp else ""), _yes(f["held"])])
    head = ["finding (Section IV-A)", "test", "figures", "verdict"]
    return [f"Fewest runs in a condition: {n}.", ""] + table(head, rows)


def curve_lines(res: dict[str, Any]) -> list[str]:
    """Return per parameter and pair the curve test: significant points and the largest effect."""
    rows = []
    blocks = [res["obs1_vs_obs2_curves"]["per_param"], res["obs1_f_vs_nf_same"]["per_param"]]
    for block in blocks:
        for p, d in block.items():
            for pair, v in d.items():
                lo, hi = v["max_ci"]
                rows.append([p, pair, len(v["significant"]), fmt(v["max_point"], 3),
                             f"{fmt(v['max_diff'], 2)} [{fmt(lo, 2)}, {fmt(hi, 2)}]", fmt(v["max_f"], 2)])
    v = res["obs2_failures_raise_p"]["curves"]
    lo, hi = v["max_ci"]
    rows.append(["P", "Obs2NF vs Obs2F", len(v["significant"]), fmt(v["max_point"], 3),
                 f"{fmt(v['max_diff'], 2)} [{fmt(lo, 2)}, {fmt(hi, 2)}]", fmt(v["max_f"], 2)])
    return table(["param", "pair", "significant points", "largest-effect point", "frequency difference there "
                  "[95 % CI]", "Cohen's f"], rows)


def profile_shifts(rows: Sequence[dict[str, Any]], pairs: Sequence[tuple[str, str]],
                   grids: Mapping[str, Sequence[float]]) -> tuple[list[list[str]], list[float]]:
    """Return per pair of profiles (NF label, F label) and cost weights a table row of the optimum's shift F - NF.

    Also returns each row's p value (one-sample t test over the sets; NaN for a pair that is not a failure shift).
    """
    by: dict[str, list[dict[str, Any]]] = {}
    pvals: list[float] = []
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
            shift = grid[ib] - grid[ia]
            d, lo, hi = mean_ci(shift)
            pvals.append(_shift_p(shift) if _failure_pair(a, b) else math.nan)
            out.append([f"{a} -> {b}", wname, fmt(float(grid[ia].mean()), 3), fmt(float(grid[ib].mean()), 3),
                        f"{fmt(d, 2)} [{fmt(lo, 2)}, {fmt(hi, 2)}]",
                        fmt(float(grid[int(np.argmin(ma.mean(0)))]), 3),
                        fmt(float(grid[int(np.argmin(mb.mean(0)))]), 3),
                        fmt(float(np.mean([r["completed"] for r in by[a]])), 2),
                        fmt(float(np.mean([r["completed"] for r in by[b]])), 2)])
    return out, pvals


def shift_table(out: list[list[str]], pvals: Sequence[float], adjusted: Sequence[float], family: int) -> list[str]:
    """Return the Markdown table of ``profile_shifts`` rows with their p and Holm-adjusted p (family of ``family``)."""
    for row, p, adj in zip(out, pvals, adjusted):
        row[5:5] = ["-", "-"] if math.isnan(p) else [f"{p:.2g}", f"{adj:.2g}" + (" *" if adj < 0.05 else "")]
    return table(["profiles", "cost weights", "mean best value (first)", "mean best value (second)",
                  "shift [95 % CI] over sets", "p (t test)", f"Holm p ({family} failure-shift tests)",
                  "best of the mean curve (first)", "(second)", "completed (first)", "(second)"], out)


def holm_with_gaps(pvals: Sequence[float]) -> list[float]:
    """Holm-adjust the p values that are not NaN as one family; NaN stays NaN."""
    adjusted = iter(holm([p for p in pvals if not math.isnan(p)]))
    return [math.nan if math.isnan(p) else next(adjusted) for p in pvals]


def profile_table(rows: Sequence[dict[str, Any]], pairs: Sequence[tuple[str, str]],
                  grids: Mapping[str, Sequence[float]]) -> list[str]:
    """Return, per pair of profiles (NF label, F label) and cost weights, the optimum's shift F - NF.

    Each shift is tested against 0 over the sets (one-sample t test); the failure shifts (an "NF" profile against an
    "F" one of the same variant, every weighting) are one family, Holm-adjusted together (the environment shifts,
    e.g. obs2 against deep, are not in it).
    """
    out, pvals = profile_shifts(rows, pairs, grids)
    return shift_table(out, pvals, holm_with_gaps(pvals), sum(not math.isnan(p) for p in pvals))


def _failure_pair(a: str, b: str) -> bool:
    """Tell whether profiles ``a`` -> ``b`` are one variant without and with failures ("P deep NF" -> "P deep F")."""
    return a.endswith(" NF") and b.startswith(a[:-3] + " F")


def _shift_p(shift: np.ndarray) -> float:
    """Return the two-sided one-sample t test p of shifts (1 when they are all equal to 0, 0 when all equal)."""
    from scipy.stats import ttest_1samp

    if np.all(shift == shift[0]):
        return 1.0 if shift[0] == 0 else 0.0
    return float(ttest_1samp(shift, 0.0).pvalue)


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
