"""Report sections that compare methods: the controllers against each other, racing against baselines.

Both use finished runs only and compare final costs by one-way ANOVA, the runs being the samples.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .analysis import ANOVA_P, mean_std_n, nanmean_std, p_against, perf_matrix, step_curve, table
from .figures import BudgetCurves, fig_budget, fig_controllers

Run = dict[str, Any]
METHOD_NAMES = {"race": "racing", "tpe": "Optuna TPE", "random": "random search"}


def _base_conditions(by_cond: dict[str, list[Run]]) -> list[str]:
    """Return the conditions of the file (without controller suffix), in order."""
    bases: list[str] = []
    for rs in by_cond.values():
        if rs[0]["base_condition"] not in bases:
            bases.append(rs[0]["base_condition"])
    return bases


def _controller_curves(by_cond: dict[str, list[Run]], base: str, ctrls: list[str], n_cycles: int
                       ) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], dict[str, np.ndarray]]:
    """Return per controller of base condition ``base``: (mean, std) of -C per cycle, final costs C."""
    curves: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    finals: dict[str, np.ndarray] = {}
    for ctrl in ctrls:
        rs = [[r for r in rs if r["done"]] for rs in by_cond.values()
              if rs[0]["base_condition"] == base and rs[0]["controller"] == ctrl]
        if not rs or not rs[0]:
            continue
        m = perf_matrix(rs[0], n_cycles)
        curves[ctrl] = nanmean_std(m)
        final = -m[:, -1]
        finals[ctrl] = final[~np.isnan(final)]
    return curves, finals


def controllers_section(by_cond: dict[str, list[Run]], cfg: dict[str, Any], out: Path) -> list[str]:
    """Return the comparison of the controllers (when the experiment has several) and its figure."""
    ctrls = list(dict.fromkeys(c.get("controller", "ld") for c in cfg["conditions"]))
    if len(ctrls) <= 1:
        return []
    n_cycles = int(cfg["cycles"])
    lines = ["## Controllers compared (LD, flock centring only, boids)", "",
             "Each controller optimised with the same racing method and budget rules, finished runs only. "
             "Final-cycle cost (mean ± std over runs, the number of runs in brackets), and the one-way ANOVA "
             f"of each other controller's final costs against LD's (runs as samples; * = p < {ANOVA_P}):", ""]
    rows = []
    curves = {}
    for base in _base_conditions(by_cond):
        curves[base], finals = _controller_curves(by_cond, base, ctrls, n_cycles)
        rows.append([base] + [mean_std_n(finals[c]) if c in finals else "-" for c in ctrls]
                    + [p_against(finals, ctrls[0], c) for c in ctrls[1:]])
    fig_controllers(curves, n_cycles, out / "controllers.png")
    lines += table(["condition"] + ctrls + [f"p, {c} vs {ctrls[0]}" for c in ctrls[1:]], rows)
    return lines + ["![controllers](controllers.png)", ""]


def _budget_points(rs: list[Run], baselines: list[Run], cond: str) -> dict[str, list[list[tuple[float, float]]]]:
    """Return per method, per finished run: (trials used, evaluated cost C) of each evaluated choice."""
    per_method: dict[str, list[list[tuple[float, float]]]] = {"race": []}
    for r in rs:
        if r["done"]:
            per_method["race"].append([(c["cum_race_trials"], c["eval"]["mean_C"])
                                       for c in r["cycles"] if c.get("eval")])
    for b in baselines:
        if b["condition"] == cond and b["done"]:
            per_method.setdefault(b["method"], []).append([(e["trials"], e["stats"]["mean_C"]) for e in b["evals"]])
    return per_method


def _budget_curves(per_method: dict[str, list[list[tuple[float, float]]]], methods: list[str]
                   ) -> tuple[dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]], dict[str, np.ndarray]] | None:
    """Return per method the (trials, mean, std) curve of the cost and the final costs (None: no trial)."""
    xmax = max((p[0] for runs in per_method.values() for pts in runs for p in pts), default=0)
    if xmax <= 0:
        return None
    grid = np.linspace(0, xmax, 200)
    curves = {}
    finals: dict[str, np.ndarray] = {}
    for method in methods:
        runs_pts = [pts for pts in per_method.get(method, []) if pts]
        if not runs_pts:
            continue
        m = np.array([step_curve(pts, grid) for pts in runs_pts])
        mean, std = nanmean_std(m)
        curves[method] = (grid, mean, std)
        finals[method] = np.array([sorted(pts)[-1][1] for pts in runs_pts])
    return curves, finals


def baselines_section(by_cond: dict[str, list[Run]], baselines: list[Run], cfg: dict[str, Any],
                      out: Path) -> list[str]:
    """Return racing against Optuna TPE and random search at equal trial budgets (when run)."""
    if not baselines:
        return []
    lines = ["## Racing against Optuna TPE and random search at equal trial budgets", "",
             "Each suggestion of a baseline is a full parameter set on the same grids, scored by the mean "
             f"cost of {baselines[0].get('trials_per_suggestion')} trials; both baselines start from the "
             "racing run's random initial set. The curves show the evaluated cost "
             f"({cfg['eval_trials']} trials, not counted in any budget) of each method's current choice "
             "(racing: the cycle's set; baselines: the best suggestion so far) against optimisation trials "
             "used, averaged over runs.", ""]
    curves: BudgetCurves = {}
    rows = []
    methods = ["race"] + [m for m in ("tpe", "random") if any(b["method"] == m for b in baselines)]
    for cond, rs in by_cond.items():
        if not any(b["condition"] == cond for b in baselines):
            continue
        found = _budget_curves(_budget_points(rs, baselines, cond), methods)
        if found is None:
            continue
        curves[cond], finals = found
        rows.append([cond] + [mean_std_n(finals[m]) if m in finals else "-" for m in methods]
                    + [p_against(finals, "race", m) for m in methods[1:]])
    if curves:
        fig_budget(curves, out / "baselines.png")
        names = [METHOD_NAMES[m] for m in methods]
        lines += table(["condition", *names] + [f"p, {METHOD_NAMES[m]} vs racing" for m in methods[1:]], rows)
        lines += ["Final evaluated cost at the end of the budget (mean ± std over finished runs, their number in "
                  f"brackets); p: one-way ANOVA against racing, runs as samples (* = p < {ANOVA_P}).", "",
                  "![racing vs baselines](baselines.png)", ""]
    return lines
