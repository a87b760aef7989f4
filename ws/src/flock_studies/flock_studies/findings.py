"""The findings of the paper's Section IV-A, tested on stored optimisation runs (issue 14).

Each finding is stated, tested the way the paper did (pointwise one-way ANOVA of the frequency
curves, p < .01, "> 1 significant point"; one-way ANOVA of performances), given a 95 % confidence
interval, and called held or not held; the null findings (6, 7) get an equivalence test (TOST) with a
stated margin instead of a post-hoc power, convergence a repeated-measures test over the same runs,
and finding 4 is tested per pair (NF, F) as the curves are (issue 25). Inputs are the run summaries
of a results store (``flock optimize``); ``runs`` selects runs
0..runs-1, so one 30-run store answers for 10 runs and for 30.
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from flocking_core.optimize.analysis import ANOVA_P, FREQ_FIRST_CYCLE, frequency_curves, oneway_p
from flocking_core.optimize.store import ResultStore

from .findings_stats import cohens_f, curve_pair_test, first_settled_rm, tost, welch_ci

__all__ = ["load_runs", "settled_performance", "mean_choice", "judge_findings", "judge_obs2", "ORDER", "PARAMS"]

ORDER = ("Obs1NF", "Obs1F", "Obs2NF", "Obs2F")  # the paper's ordering, best first
PAIRS = {"NF": ("Obs1NF", "Obs2NF"), "F": ("Obs1F", "Obs2F")}  # Obs1 against Obs2, without and with failures
MARGIN_P = 0.5  # TOST margin of the mean chosen P (one step of the P grid)
MARGIN_FREQ = 0.2  # TOST margin of a frequency-curve point (a fifth of the cycles 4-10)
MARGIN_N = 1.0  # TOST margin of the mean chosen N (one step of the N grid)
PARAMS = ("V", "N", "C", "M", "K0", "K1", "K2", "P")
Runs = dict[str, list[dict[str, Any]]]


def load_runs(db: str, experiment: str, runs: int, method: str = "race") -> Runs:
    """Return per condition the finished run summaries 0..runs-1 of ``experiment`` (sorted by run)."""
    out: Runs = {}
    with ResultStore(db, readonly=True) as store:
        for r in store.runs(experiment, method=method):
            if r["done"] and r["run"] < runs:
                out.setdefault(r["condition"], []).append(r)
    return {c: sorted(v, key=lambda r: r["run"]) for c, v in out.items()}


def settled_performance(run: dict[str, Any], first: int = FREQ_FIRST_CYCLE) -> float:
    """Return a run's mean evaluated performance -C over cycles >= ``first`` (the settled cycles)."""
    vals = [-c["eval"]["mean_C"] for c in run["cycles"] if c["cycle"] >= first and c.get("eval")]
    return float(np.mean(vals))


def mean_choice(run: dict[str, Any], param: str, grid: Sequence[float], first: int = FREQ_FIRST_CYCLE) -> float:
    """Return the mean value of ``param`` chosen in cycles >= ``first``."""
    return float(np.mean([grid[c["indices"][param]] for c in run["cycles"] if c["cycle"] >= first]))


def _pair(a: np.ndarray, b: np.ndarray, margin: float | None = None) -> dict[str, Any]:
    """Compare two samples: difference and 95 % CI, ANOVA p, Cohen's f (and the TOST within +-``margin``)."""
    diff, lo, hi = welch_ci(a, b)
    out = {"diff": diff, "ci": (lo, hi), "p": oneway_p([a, b]), "f": cohens_f([a, b])}
    return out if margin is None else {**out, "tost": tost(a, b, margin)}


def _curve_tost(a: np.ndarray, b: np.ndarray, margin: float = MARGIN_FREQ) -> dict[str, Any]:
    """TOST of every point of two frequency curves (runs x points): equivalent at all, and the largest bound."""
    tests = [tost(a[:, j], b[:, j], margin) for j in range(a.shape[1])]
    return {"margin": margin, "equivalent": all(t["equivalent"] for t in tests),
            "bound": max(t["bound"] for t in tests), "p_max": max(t["p"] for t in tests)}


def _order(runs: Runs) -> dict[str, Any]:
    """Obs1NF > Obs1F > Obs2NF > Obs2F in settled performance (cycles 4-10), pair by pair."""
    perf = {c: np.array([settled_performance(r) for r in runs[c]]) for c in ORDER}
    pairs = {f"{a} > {b}": _pair(perf[a], perf[b]) for a, b in zip(ORDER, ORDER[1:])}
    held = all(v["diff"] > 0 for v in pairs.values())
    return {"means": {c: float(perf[c].mean()) for c in ORDER}, "pairs": pairs, "held": held,
            "all_significant": all(v["p"] < ANOVA_P for v in pairs.values())}


def _first_settled(runs: list[dict[str, Any]], cycles: int) -> int:
    """Return the first cycle c from which the ANOVA over cycles c..last finds no difference (p >= .01)."""
    m = np.array([[-c["eval"]["mean_C"] for c in r["cycles"]] for r in runs])
    for c in range(1, cycles):
        if oneway_p([m[:, k] for k in range(c, cycles + 1)]) >= ANOVA_P:
            return c
    return cycles


def _convergence(runs: Runs) -> dict[str, Any]:
    """Find per condition the first cycle after which performance is stable (paper: 4).

    The verdict's test is paired (repeated-measures ANOVA, the same runs at every cycle); the one-way ANOVA that
    takes the cycles as independent groups is kept for comparison.
    """
    oneway = {c: _first_settled(runs[c], len(runs[c][0]["cycles"]) - 1) for c in ORDER}
    first = {c: first_settled_rm(np.array([[-x["eval"]["mean_C"] for x in r["cycles"]] for r in runs[c]]), ANOVA_P)
             for c in ORDER}
    return {"first_settled_cycle": first, "first_settled_cycle_oneway": oneway, "test": "repeated-measures ANOVA",
            "held": all(v <= 4 for v in first.values())}


def _trapped(runs: Runs, conditions: Sequence[str] = ORDER) -> dict[str, Any]:
    """Find the runs left far behind (paper: small std, 'not susceptible to being trapped')."""
    out: dict[str, Any] = {}
    for c in conditions:
        cost = np.array([-settled_performance(r) for r in runs[c]])
        med = float(np.median(cost))
        out[c] = {"trapped_runs": [int(r["run"]) for r, x in zip(runs[c], cost) if x > 2.0 * med],
                  "median_cost": med, "std_cost": float(cost.std(ddof=1)), "worst_cost": float(cost.max())}
    return {"per_condition": out, "held": not any(v["trapped_runs"] for v in out.values())}


def _curves(runs: Runs, grids: Mapping[str, Sequence[float]]) -> dict[str, dict[str, np.ndarray]]:
    """Return per parameter and condition the frequency curves (runs x points)."""
    return {p: {c: frequency_curves(runs[c], p, len(grids[p])) for c in ORDER} for p in PARAMS}


def _curve_pairs(curves: dict, grids: Mapping[str, Sequence[float]],
                 pairs: Sequence[tuple[str, str]]) -> dict[str, dict[str, Any]]:
    """Return per parameter and pair of conditions the paper's curve test (``curve_pair_test``)."""
    return {p: {f"{a} vs {b}": curve_pair_test(curves[p][a], curves[p][b], list(grids[p])) for a, b in pairs}
            for p in PARAMS}


def _each_pair_differs(across: dict[str, dict[str, Any]]) -> bool:
    """Tell whether every pair has some parameter (not necessarily the same) with > 1 significant point."""
    pairs = next(iter(across.values())).keys()
    return all(any(across[p][pair]["differ"] for p in across) for pair in pairs)


def _smaller_n(n_choice: dict[str, np.ndarray], n_curves: dict[str, Any]) -> dict[str, Any]:
    """Test finding 4 per pair (NF, F): the mean chosen N (Obs2 - Obs1, ANOVA) and the paper's curve criterion."""
    per_pair = {}
    for name, (one, two) in PAIRS.items():
        pair = _pair(n_choice[two], n_choice[one], MARGIN_N)
        curve = n_curves[f"{one} vs {two}"]
        per_pair[name] = {**pair, "mean_obs1": float(n_choice[one].mean()), "mean_obs2": float(n_choice[two].mean()),
                          "mean_held": bool(pair["diff"] < 0 and pair["p"] < ANOVA_P),
                          "curve_points": curve["significant"], "curve_held": bool(curve["differ"])}
    n_obs1 = np.concatenate([n_choice["Obs1NF"], n_choice["Obs1F"]])
    n_obs2 = np.concatenate([n_choice["Obs2NF"], n_choice["Obs2F"]])
    pooled = {**_pair(n_obs2, n_obs1), "mean_obs1": float(n_obs1.mean()), "mean_obs2": float(n_obs2.mean())}
    return {"per_pair": per_pair, "pooled": pooled,
            "held": all(v["mean_held"] and v["curve_held"] for v in per_pair.values())}


def judge_findings(runs: Runs, grids: Mapping[str, Sequence[float]]) -> dict[str, Any]:
    """Test every finding of Section IV-A on ``runs``; returns JSON-ready results with verdicts."""
    curves = _curves(runs, grids)
    across = _curve_pairs(curves, grids, [("Obs1NF", "Obs2NF"), ("Obs1F", "Obs2F")])
    within1 = _curve_pairs(curves, grids, [("Obs1NF", "Obs1F")])
    p_pair = curve_pair_test(curves["P"]["Obs2NF"], curves["P"]["Obs2F"], list(grids["P"]))
    choice = {p: {c: np.array([mean_choice(r, p, grids[p]) for r in runs[c]]) for c in ORDER} for p in ("N", "P")}
    differ_params = [p for p in PARAMS if all(v["differ"] for v in across[p].values())]
    return {
        "runs_per_condition": {c: len(runs[c]) for c in ORDER},
        "order": _order(runs),
        "convergence": _convergence(runs),
        "not_trapped": _trapped(runs),
        "obs1_vs_obs2_curves": {"per_param": across, "differ_in_both_pairs": differ_params,
                                "held": bool(differ_params),  # strict: one parameter differs in both pairs
                                "held_per_pair": _each_pair_differs(across)},
        "obs1_f_vs_nf_same": {"per_param": within1,
                              "held": not any(v["differ"] for d in within1.values() for v in d.values()),
                              "tost": {p: _curve_tost(curves[p]["Obs1NF"], curves[p]["Obs1F"]) for p in PARAMS}},
        "obs2_smaller_n": _smaller_n(choice["N"], across["N"]),
        "obs2_failures_raise_p": {"curves": p_pair, "mean_p": _pair(choice["P"]["Obs2F"], choice["P"]["Obs2NF"],
                                                                    MARGIN_P),
                                  "held": bool(p_pair["differ"] and choice["P"]["Obs2F"].mean()
                                               > choice["P"]["Obs2NF"].mean())},
    }


def judge_obs2(runs: Runs, grids: Mapping[str, Sequence[float]]) -> dict[str, Any]:
    """Test the Obs2 findings (order, trap, failures raise P) on a variant's Obs2NF and Obs2F runs."""
    nf, f = runs["Obs2NF"], runs["Obs2F"]
    perf = {c: np.array([settled_performance(r) for r in runs[c]]) for c in ("Obs2NF", "Obs2F")}
    p_curves = curve_pair_test(frequency_curves(nf, "P", len(grids["P"])), frequency_curves(f, "P", len(grids["P"])),
                               list(grids["P"]))
    mean_p = _pair(np.array([mean_choice(r, "P", grids["P"]) for r in f]),
                   np.array([mean_choice(r, "P", grids["P"]) for r in nf]), MARGIN_P)
    return {"runs": {c: len(runs[c]) for c in ("Obs2NF", "Obs2F")}, "order": _pair(perf["Obs2NF"], perf["Obs2F"]),
            "trapped": _trapped({"Obs2NF": nf, "Obs2F": f}, ("Obs2NF", "Obs2F")),
            "trials": {c: float(np.mean([r["trials_used"] for r in runs[c]])) for c in ("Obs2NF", "Obs2F")},
            "cap_hits": {c: int(sum(r["cap_hits"] for r in runs[c])) for c in ("Obs2NF", "Obs2F")},
            "p_curves": p_curves, "mean_p": mean_p, "convergence": {
                c: first_settled_rm(np.array([[-x["eval"]["mean_C"] for x in r["cycles"]] for r in runs[c]]), ANOVA_P)
                for c in ("Obs2NF", "Obs2F")},
            "failures_raise_p": bool(p_curves["differ"] and mean_p["diff"] > 0)}
