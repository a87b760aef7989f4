"""The optimisation report: Markdown + PNG figures from a results database.

Sections: trials used and wall time; how the races ended; per-cycle performance, mean and std over
runs per condition (paper Fig. 5); result frequency curves of all 8 parameters per condition (for
each run the values chosen in cycles 4..10 are pooled and histogrammed over the design points, then
averaged over runs; Figs. 6 and 7 are those of N and P); the pointwise one-way ANOVA between
conditions' curves (p < .01, the runs being the samples); the final optimised parameter sets;
controllers compared (when the experiment has several) and racing against Optuna TPE and random
search at equal trial budgets (when it has baselines), both in ``report_compare``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import numpy as np

from flocking_core.ld.params import PARAM_NAMES

from .analysis import ANOVA_P, FREQ_FIRST_CYCLE, fmt, frequency_curves, nanmean_std, perf_matrix, pointwise_anova, table
from .diagnostics import race_endings, summarise_endings
from .figures import fig_frequency_all, fig_performance
from .report_compare import baselines_section, controllers_section
from .store import ResultStore, StoreError

Run = dict[str, Any]


@dataclass
class ReportData:
    """What the report reads from the store: one experiment's runs and sessions."""

    db_path: Path
    meta: dict[str, Any]
    races: list[Run]
    baselines: list[Run]
    sessions: list[dict[str, Any]]
    n_trials: int

    @property
    def name(self) -> str:
        """Return the experiment's name."""
        return str(self.meta["name"])

    @property
    def cfg(self) -> dict[str, Any]:
        """Return the experiment's resolved configuration (``Experiment.resolved()``)."""
        return dict(self.meta["resolved"])

    def cond_order(self) -> list[str]:
        """Return the condition names in the experiment's order."""
        return [c["name"] for c in self.cfg["conditions"]]

    def by_condition(self) -> dict[str, list[Run]]:
        """Return the racing runs per condition, conditions in the experiment's order, runs by number."""
        order = self.cond_order()
        by_cond: dict[str, list[Run]] = {}
        for r in sorted(self.races, key=lambda r: (order.index(r["condition"]) if r["condition"] in order else 99,
                                                   r["run"])):
            by_cond.setdefault(r["condition"], []).append(r)
        return by_cond


def read_report_data(db_path: Path, experiment: Optional[str]) -> ReportData:
    """Read experiment ``experiment`` (or the only one) from the results database."""
    with ResultStore(db_path, readonly=True) as store:
        exps = store.experiments()
        if not exps:
            raise StoreError(f"{db_path} holds no experiment")
        names = ", ".join(e["name"] for e in exps)
        if experiment is None:
            if len(exps) > 1:
                raise StoreError(f"{db_path} holds several experiments ({names}); pick one with --experiment")
            meta = exps[0]
        else:
            found = [e for e in exps if e["name"] == experiment]
            if not found:
                raise StoreError(f"{db_path} holds no experiment '{experiment}' (has: {names})")
            meta = found[0]
        name = meta["name"]
        races = store.runs(name, "race")
        baselines = [r for r in store.runs(name) if r["method"] != "race"]
        return ReportData(db_path, meta, races, baselines, store.sessions(name), store.count_trials(name))


def write_report(db_path: Union[str, Path], out_dir: Union[str, Path], experiment: Optional[str] = None) -> Path:
    """Write ``report.md`` and its PNG figures into ``out_dir``; returns the Markdown's path."""
    data = read_report_data(Path(db_path), experiment)
    cfg = data.cfg
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    by_cond = data.by_condition()
    lines = _header(data) + _trials_section(data, by_cond) + _racing_section(data)
    if by_cond:
        ld_conds = {c: rs for c, rs in by_cond.items() if rs[0]["controller"] == "ld"}
        groups = ld_conds or by_cond
        lines += _performance_section(groups, int(cfg["cycles"]), out)
        lines += _frequency_section(groups, cfg, out)
        lines += _final_sets_section(by_cond, cfg)
    lines += controllers_section(by_cond, cfg, out)
    lines += baselines_section(by_cond, data.baselines, cfg, out)
    lines += ["## Experiment file", "", "```yaml", data.meta["yaml"].rstrip(), "```", ""]
    md = out / "report.md"
    md.write_text("\n".join(lines), encoding="utf-8")
    return md


def _grids(cfg: dict[str, Any]) -> dict[str, list[float]]:
    """Return the design grids of the LD parameters, in PARAM_NAMES order."""
    return {k: list(cfg["grids"][k]) for k in PARAM_NAMES if k in cfg["grids"]}


def _header(data: ReportData) -> list[str]:
    """Return the title and the racing settings."""
    cfg = data.cfg
    return [
        f"# Off-line optimisation report: {data.name}", "",
        f"Results database: `{data.db_path}`. Racing: eta = {cfg['eta']}, gamma = {cfg['gamma']}, "
        f"epsilon = {cfg['epsilon']}, iteration cap = {cfg['max_iterations']}, {cfg['eval_trials']} "
        f"evaluation trials per cycle, {int(cfg['cycles'])} cycles, {cfg['runs']} runs per condition, trial timeout "
        f"{cfg['timeout']} s, experiment seed {cfg['seed']}.",
        "",
    ]


def _trials_section(data: ReportData, by_cond: dict[str, list[Run]]) -> list[str]:
    """Return trials used per condition, sessions and wall time."""
    lines = ["## Trials used and wall time", ""]
    rows = []
    for cond, rs in by_cond.items():
        used = np.array([r["trials_used"] for r in rs], dtype=float)
        n_races = sum(len(r["races"]) for r in rs)
        caps = sum(r["cap_hits"] for r in rs)
        rows.append([
            cond, f"{sum(r['done'] for r in rs)}/{len(rs)}",
            f"{used.mean():.0f} ± {used.std(ddof=1) if len(used) > 1 else 0:.0f}",
            str(int(used.sum())),
            str(sum(r["trials_evaluated"] if "trials_evaluated" in r else r["trials_used"] for r in rs)),
            str(sum(r["eval_trials_used"] for r in rs)), f"{caps}/{n_races}",
        ])
    lines += table(["condition", "runs done", "race trials per run", "race trials", "race trials evaluated",
                    "evaluation trials", "races that hit the cap"], rows)
    sessions = data.sessions
    wall = sum((s["end"] or s["last_seen"]) - s["start"] for s in sessions)
    evaluated = sum(s["trials_evaluated"] for s in sessions)
    return lines + [
        f"{data.n_trials} trials stored. {len(sessions)} session(s) of `flock optimize`, {wall:.0f} s of wall time "
        f"in all ({evaluated} trials evaluated, {evaluated / wall if wall > 0 else 0:.0f} trials/s).",
        "Race trials evaluated exceed race trials used only with runner lookahead > 1 (speculative iterations "
        "of points removed meanwhile). A race that hits the iteration cap picks the best mean of its active points.",
        "",
    ]


def _ending_row(cond: str, s: dict[str, Any]) -> list[str]:
    """Return one row of the race-ending table (``diagnostics.summarise_endings`` of a condition)."""
    early = s["early"]
    ratio = (f"{fmt(s['ratio_median'], 2)} ({fmt(s['ratio_q1'], 2)}-{fmt(s['ratio_q3'], 2)})"
             if math.isfinite(s["ratio_median"]) else "-")
    needed = f"{s['iterations_needed_median']:.0f}" if math.isfinite(s["iterations_needed_median"]) else "-"
    return [cond, str(s["races"]), f"{s['capped']} ({100.0 * s['capped'] / max(1, s['races']):.0f} %)",
            f"{np.median(early):.0f}" if early else "-", fmt(s["mean_eliminated"], 2),
            fmt(s["mean_final_active_capped"], 2), ratio, needed]


def _racing_section(data: ReportData) -> list[str]:
    """Return how the races ended, and how far the eta rule was from firing (``diagnostics``)."""
    cfg, cond_order = data.cfg, data.cond_order()
    eta, cap = float(cfg["eta"]), int(cfg["max_iterations"])
    endings = race_endings(data.db_path, data.name, float(cfg["gamma"]), cfg.get("quantile", "fast"))
    summary = summarise_endings(endings, eta, cap)
    if not summary:
        return []
    rows = [_ending_row(cond, summary[cond])
            for cond in sorted(summary, key=lambda c: cond_order.index(c) if c in cond_order else 99)]
    lines = ["## How the races ended", "",
             "A race ends early when one point is left: by Tukey elimination, or because the eta rule removed "
             "every other point at once. Eq. 9 is applied literally: with y = -C < 0, (1 - eta) x P_max = P_max + "
             "eta x |P_max|, so a point goes once its gap to the best, P_max - mean_i, exceeds D - eta x |P_max|, "
             f"and every other point goes at once, ending the race, as soon as D < eta x |P_max| (eta = {eta}). "
             f"For each race that hit "
             f"the cap ({cap} iterations), D over its final active points is recomputed from the stored trials. "
             "D shrinks about as 1/sqrt(iterations), so the last column is the iterations the median capped race "
             f"would have needed before the eta rule could end it: {cap} x (median ratio / eta)^2.", ""]
    return lines + table(["condition", "races", "hit the cap", "median iterations of early ends",
                          "points removed per race", "points left at the cap",
                          "D / \\|P_max\\| at the cap: median (quartiles)", "iterations the eta rule needs"], rows)


def _performance_section(groups: dict[str, list[Run]], n_cycles: int, out: Path) -> list[str]:
    """Return Fig. 5 and its table: performance -C per cycle, mean ± std over runs."""
    fig_performance(groups, n_cycles, out / "fig5_performance.png", "Per-cycle flocking performance")
    lines = ["## Per-cycle performance (Fig. 5)", "", "![per-cycle performance](fig5_performance.png)", ""]
    mats = {c: nanmean_std(perf_matrix(rs, n_cycles)) for c, rs in groups.items()}
    rows = [[str(cy)] + [f"{fmt(mats[c][0][cy])} ± {fmt(mats[c][1][cy], 2)}" for c in groups]
            for cy in range(n_cycles + 1)]
    return lines + ["Performance -C of each cycle's parameter set (mean ± std over runs):", ""] + table(
        ["cycle"] + list(groups), rows)


def _anova_rows(grids: dict[str, list[float]],
                curves: dict[str, dict[str, np.ndarray]]) -> tuple[list[list[str]], list[list[str]]]:
    """Return the ANOVA rows (all conditions; per pair) of every parameter with >= 2 conditions."""
    anova_rows, pair_rows = [], []
    for p, per_condition in curves.items():
        if len(per_condition) < 2:
            continue
        all_p, pairs = pointwise_anova(per_condition)
        sig = int(np.sum(all_p < ANOVA_P))
        anova_rows.append([p, str(len(grids[p])), str(sig),
                           ", ".join(fmt(g, 3) for g, pv in zip(grids[p], all_p) if pv < ANOVA_P) or "-"])
        for (a, b), pv in pairs.items():
            pair_rows.append([p, f"{a} vs {b}", f"{int(np.sum(pv < ANOVA_P))}/{len(grids[p])}"])
    return anova_rows, pair_rows


def _frequency_section(groups: dict[str, list[Run]], cfg: dict[str, Any], out: Path) -> list[str]:
    """Return the frequency curves of every parameter (Figs. 6, 7) and their pointwise ANOVA."""
    n_cycles = int(cfg["cycles"])
    grids = _grids(cfg)
    pooled = (f"{FREQ_FIRST_CYCLE}-{n_cycles}" if n_cycles >= FREQ_FIRST_CYCLE
              else f"1-{n_cycles} (fewer than {FREQ_FIRST_CYCLE} cycles)")
    lines = ["## Optimal result frequency curves (Figs. 6, 7 and the other parameters)", "",
             f"For each run the values chosen in cycles {pooled} are pooled, histogrammed over the "
             "design points and averaged over the runs.", ""]
    curves = {p: {c: frequency_curves(rs, p, len(grids[p])) for c, rs in groups.items()} for p in list(grids)[:8]}
    fig_frequency_all(grids, curves, out)
    anova_rows, pair_rows = _anova_rows(grids, curves)
    lines += ["![frequency curves, all parameters](freq_all.png)", "",
              "Fig. 6 (N): ![N](freq_N.png) Fig. 7 (P): ![P](freq_P.png)", ""]
    lines += ["Per-parameter figures: " + ", ".join(f"[{p}](freq_{p}.png)" for p in grids), ""]
    if anova_rows:
        lines += [f"### Pointwise one-way ANOVA between conditions (p < {ANOVA_P})", "",
                  "At every design point, the runs' frequencies of the conditions are compared "
                  "(scipy.stats.f_oneway; constant data: significant iff the means differ).", ""]
        lines += table(["parameter", "design points", "significant points (all conditions)", "where"], anova_rows)
        lines += ["Significant points per pair of conditions:", ""]
        lines += table(["parameter", "pair", "significant points"], pair_rows)
    return lines


def _final_sets_section(by_cond: dict[str, list[Run]], cfg: dict[str, Any]) -> list[str]:
    """Return per condition the last cycle's parameter set of every run and its evaluated cost."""
    params: Sequence[str] = list(_grids(cfg))
    lines = ["## Final optimised parameter sets", ""]
    for cond, rs in by_cond.items():
        rows = []
        for r in rs:
            last = r["cycles"][-1]
            ev = last.get("eval")
            rows.append([str(r["run"]), str(last["cycle"])] + [fmt(last["params"][p], 3) for p in params]
                        + [fmt(ev["mean_C"]) if ev else "-", fmt(ev["std_C"], 3) if ev else "-"])
        lines += [f"### {cond}", ""] + table(["run", "cycle", *params, "cost C", "std C"], rows)
    return lines
