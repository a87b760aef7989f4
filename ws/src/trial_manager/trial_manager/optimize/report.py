"""The optimisation report: Markdown + PNG figures from a results database.

Sections: trials used and wall time; per-cycle performance, mean and std over runs per condition
(paper Fig. 5); result frequency curves of all 8 parameters per condition (for each run the
values chosen in cycles 4..10 are pooled and histogrammed over the design points, then averaged
over runs; Figs. 6 and 7 are those of N and P); the pointwise one-way ANOVA between conditions'
curves (p < .01, the runs being the samples); the final optimised parameter sets; controllers
compared (when the experiment has several); racing against Optuna TPE and random search at equal
trial budgets (when it has baselines).
"""

from __future__ import annotations

import math
import warnings
from itertools import combinations
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from .store import ResultStore, StoreError

__all__ = ["write_report", "frequency_curves", "pointwise_anova", "FREQ_FIRST_CYCLE"]

FREQ_FIRST_CYCLE = 4  # frequency curves pool the values chosen in cycles 4..last (paper: 4-10)
ANOVA_P = 0.01


# --------------------------------------------------------------------------- analysis


def frequency_curves(runs: Sequence[dict], param: str, n_points: int, first_cycle: int = FREQ_FIRST_CYCLE) -> np.ndarray:
    """Per run (rows): frequency of each design point (columns) among the values of ``param``
    chosen in cycles >= ``first_cycle`` (fewer cycles: all cycles >= 1). Rows sum to 1."""
    out = []
    for r in runs:
        cycles = [c for c in r["cycles"] if c["cycle"] >= 1]
        last = max((c["cycle"] for c in cycles), default=0)
        lo = first_cycle if last >= first_cycle else 1
        chosen = [c["indices"][param] for c in cycles if c["cycle"] >= lo]
        hist = np.bincount(np.asarray(chosen, dtype=int), minlength=n_points).astype(float)
        out.append(hist / max(1, len(chosen)))
    return np.array(out).reshape(len(out), n_points)


def _oneway_p(groups: Sequence[np.ndarray]) -> float:
    """One-way ANOVA p-value; constant data: p = 1 if all means agree, else 0; nan if too few."""
    from scipy.stats import f_oneway

    groups = [np.asarray(g, dtype=float) for g in groups]
    n_total = sum(g.size for g in groups)
    if len(groups) < 2 or any(g.size < 1 for g in groups) or n_total - len(groups) < 1:
        return math.nan
    grand = np.concatenate(groups).mean()
    ss_between = sum(g.size * (g.mean() - grand) ** 2 for g in groups)
    ss_within = sum(((g - g.mean()) ** 2).sum() for g in groups)
    if ss_within <= 1e-15:
        return 0.0 if ss_between > 1e-15 else 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = float(f_oneway(*groups).pvalue)
    return 1.0 if math.isnan(p) else p


def pointwise_anova(curves: Dict[str, np.ndarray]) -> Tuple[np.ndarray, Dict[Tuple[str, str], np.ndarray]]:
    """p-values per design point: across all conditions, and for every pair of conditions.
    ``curves``: condition -> (runs x points) frequency curves."""
    names = list(curves)
    n_points = next(iter(curves.values())).shape[1]
    all_p = np.array([_oneway_p([curves[c][:, j] for c in names]) for j in range(n_points)])
    pairs = {}
    for a, b in combinations(names, 2):
        pairs[(a, b)] = np.array([_oneway_p([curves[a][:, j], curves[b][:, j]]) for j in range(n_points)])
    return all_p, pairs


def _perf_matrix(runs: Sequence[dict], n_cycles: int) -> np.ndarray:
    """(runs x cycles 0..n) evaluated performance -C, NaN where not evaluated yet."""
    m = np.full((len(runs), n_cycles + 1), np.nan)
    for i, r in enumerate(runs):
        for c in r["cycles"]:
            if c.get("eval") is not None and c["cycle"] <= n_cycles:
                m[i, c["cycle"]] = -c["eval"]["mean_C"]
    return m


def _nanmean_std(m: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mean = np.nanmean(m, axis=0)
        cnt = np.sum(~np.isnan(m), axis=0)
        std = np.where(cnt > 1, np.nanstd(m, axis=0, ddof=1) if m.shape[0] > 1 else 0.0, 0.0)
    return mean, std


def _step_curve(points: Sequence[Tuple[float, float]], grid: np.ndarray) -> np.ndarray:
    """Value of the latest point with x <= grid (NaN before the first)."""
    pts = sorted(points)
    xs = np.array([p[0] for p in pts])
    ys = np.array([p[1] for p in pts])
    idx = np.searchsorted(xs, grid, side="right") - 1
    return np.where(idx >= 0, ys[np.clip(idx, 0, None)], np.nan)


# --------------------------------------------------------------------------- figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fig_performance(groups: Dict[str, List[dict]], n_cycles: int, path: Path, title: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    x = np.arange(n_cycles + 1)
    for name, runs in groups.items():
        mean, std = _nanmean_std(_perf_matrix(runs, n_cycles))
        ax.errorbar(x, mean, yerr=std, marker="o", ms=4, capsize=3, label=f"{name} ({len(runs)} runs)")
    ax.set_xlabel("optimisation cycle (0 = random initial set)")
    ax.set_ylabel("performance -C (mean ± std over runs)")
    ax.set_title(title)
    ax.set_xticks(x)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fig_frequency(param: str, grid: Sequence[float], curves: Dict[str, np.ndarray], path: Optional[Path], ax=None) -> None:
    plt = _plt()
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(6, 4))
    for name, c in curves.items():
        ax.plot(grid, c.mean(axis=0), marker="o", ms=3, label=name)
    ax.set_xlabel(f"{param} design point")
    ax.set_ylabel("frequency (mean over runs)")
    ax.set_title(f"optimal result frequency: {param}")
    ax.grid(alpha=0.3)
    if own:
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)


def _fig_budget(curves: Dict[str, Dict[str, Tuple[np.ndarray, np.ndarray, np.ndarray]]], path: Path) -> None:
    plt = _plt()
    n = len(curves)
    cols = min(2, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 4 * rows), squeeze=False)
    for ax, (cond, methods) in zip(axes.ravel(), curves.items()):
        for method, (x, mean, std) in methods.items():
            ax.plot(x, mean, label=method)
            ax.fill_between(x, mean - std, mean + std, alpha=0.15)
        ax.set_title(cond)
        ax.set_xlabel("optimisation trials used")
        ax.set_ylabel("evaluated cost C of the current choice")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --------------------------------------------------------------------------- the report


def _mean_std_n(values: np.ndarray) -> str:
    """"mean ± std (n)" of a sample (std 0 for one value)."""
    std = values.std(ddof=1) if values.size > 1 else 0.0
    return f"{_fmt(float(values.mean()))} ± {_fmt(float(std), 2)} ({values.size})"


def _p_against(samples: Dict[str, np.ndarray], reference: str, other: str) -> str:
    """One-way ANOVA p of ``other`` against ``reference`` ("-" when either is missing or too small)."""
    if reference not in samples or other not in samples:
        return "-"
    p = _oneway_p([samples[reference], samples[other]])
    return "-" if math.isnan(p) else f"{p:.3g}{' *' if p < ANOVA_P else ''}"


def _fmt(x: Optional[float], digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}g}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> List[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out + [""]


def _racing_section(db_path: Path, name: str, cfg: dict, cond_order: Sequence[str]) -> List[str]:
    """How the races ended, and how far the eta rule was from firing (``diagnostics``)."""
    from .diagnostics import race_endings, summarise_endings

    eta, cap = float(cfg["eta"]), int(cfg["max_iterations"])
    summary = summarise_endings(race_endings(db_path, name, float(cfg["gamma"]), cfg.get("quantile", "fast")), eta, cap)
    if not summary:
        return []
    rows = []
    for cond in sorted(summary, key=lambda c: cond_order.index(c) if c in cond_order else 99):
        s = summary[cond]
        early = s["early"]
        rows.append([
            cond, str(s["races"]), f"{s['capped']} ({100.0 * s['capped'] / max(1, s['races']):.0f} %)",
            f"{np.median(early):.0f}" if early else "-", _fmt(s["mean_eliminated"], 2), _fmt(s["mean_final_active_capped"], 2),
            f"{_fmt(s['ratio_median'], 2)} ({_fmt(s['ratio_q1'], 2)}-{_fmt(s['ratio_q3'], 2)})"
            if math.isfinite(s["ratio_median"]) else "-",
            f"{s['iterations_needed_median']:.0f}" if math.isfinite(s["iterations_needed_median"]) else "-",
        ])
    lines = ["## How the races ended", "",
             "A race ends early when one point is left: by Tukey elimination, or because the eta rule removed "
             "every other point at once. The eta rule does that "
             f"once the Tukey critical difference D falls below eta x |P_max| (eta = {eta}). For each race that hit "
             f"the cap ({cap} iterations), D over its final active points is recomputed from the stored trials. "
             "D shrinks about as 1/sqrt(iterations), so the last column is the iterations the median capped race "
             f"would have needed before the eta rule could end it: {cap} x (median ratio / eta)^2.", ""]
    lines += _table(["condition", "races", "hit the cap", "median iterations of early ends", "points removed per race",
                     "points left at the cap", "D / \\|P_max\\| at the cap: median (quartiles)", "iterations the eta rule needs"], rows)
    return lines


def write_report(db_path: Union[str, Path], out_dir: Union[str, Path], experiment: Optional[str] = None) -> Path:
    """Write ``report.md`` and its PNG figures into ``out_dir``; returns the Markdown's path."""
    db_path = Path(db_path)
    with ResultStore(db_path, readonly=True) as store:
        exps = store.experiments()
        if not exps:
            raise StoreError(f"{db_path} holds no experiment")
        if experiment is None:
            if len(exps) > 1:
                raise StoreError(f"{db_path} holds several experiments ({', '.join(e['name'] for e in exps)}); pick one with --experiment")
            meta = exps[0]
        else:
            found = [e for e in exps if e["name"] == experiment]
            if not found:
                raise StoreError(f"{db_path} holds no experiment '{experiment}' (has: {', '.join(e['name'] for e in exps)})")
            meta = found[0]
        name = meta["name"]
        races = store.runs(name, "race")
        baselines = [r for r in store.runs(name) if r["method"] != "race"]
        sessions = store.sessions(name)
        n_trials = store.count_trials(name)
    cfg = meta["resolved"]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n_cycles = int(cfg["cycles"])
    from ld_flocking.params import PARAM_NAMES

    grids = {k: list(cfg["grids"][k]) for k in PARAM_NAMES if k in cfg["grids"]}
    params = list(grids)
    cond_order = [c["name"] for c in cfg["conditions"]]
    by_cond: Dict[str, List[dict]] = {}
    for r in sorted(races, key=lambda r: (cond_order.index(r["condition"]) if r["condition"] in cond_order else 99, r["run"])):
        by_cond.setdefault(r["condition"], []).append(r)
    ld_conds = {c: rs for c, rs in by_cond.items() if rs[0]["controller"] == "ld"}
    lines: List[str] = [f"# Off-line optimisation report: {name}", ""]
    lines += [
        f"Results database: `{db_path}`. Racing: eta = {cfg['eta']}, gamma = {cfg['gamma']}, "
        f"epsilon = {cfg['epsilon']}, iteration cap = {cfg['max_iterations']}, {cfg['eval_trials']} "
        f"evaluation trials per cycle, {n_cycles} cycles, {cfg['runs']} runs per condition, trial timeout "
        f"{cfg['timeout']} s, experiment seed {cfg['seed']}.",
        "",
    ]

    # ---------------------------------------------------------------- trials and wall time
    lines += ["## Trials used and wall time", ""]
    rows = []
    for cond, rs in by_cond.items():
        used = np.array([r["trials_used"] for r in rs], dtype=float)
        n_races = sum(len(r["races"]) for r in rs)
        caps = sum(r["cap_hits"] for r in rs)
        rows.append([
            cond, f"{sum(r['done'] for r in rs)}/{len(rs)}", f"{used.mean():.0f} ± {used.std(ddof=1) if len(used) > 1 else 0:.0f}",
            str(int(used.sum())), str(sum(r.get("trials_evaluated", r["trials_used"]) for r in rs)),
            str(sum(r["eval_trials_used"] for r in rs)), f"{caps}/{n_races}",
        ])
    lines += _table(["condition", "runs done", "race trials per run", "race trials", "race trials evaluated",
                     "evaluation trials", "races that hit the cap"], rows)
    wall = sum((s["end"] or s["last_seen"]) - s["start"] for s in sessions)
    evaluated = sum(s["trials_evaluated"] for s in sessions)
    lines += [
        f"{n_trials} trials stored. {len(sessions)} session(s) of `flock optimize`, {wall:.0f} s of wall time in all "
        f"({evaluated} trials evaluated, {evaluated / wall if wall > 0 else 0:.0f} trials/s).",
        "Race trials evaluated exceed race trials used only with runner lookahead > 1 (speculative iterations "
        "of points removed meanwhile). A race that hits the iteration cap picks the best mean of its active points.",
        "",
    ]

    lines += _racing_section(db_path, name, cfg, cond_order)

    # ---------------------------------------------------------------- Fig. 5
    if by_cond:
        groups = ld_conds or by_cond
        _fig_performance(groups, n_cycles, out / "fig5_performance.png", "Per-cycle flocking performance")
        lines += ["## Per-cycle performance (Fig. 5)", "", "![per-cycle performance](fig5_performance.png)", ""]
        header = ["cycle"] + list(groups)
        rows = []
        mats = {c: _nanmean_std(_perf_matrix(rs, n_cycles)) for c, rs in groups.items()}
        for cy in range(n_cycles + 1):
            rows.append([str(cy)] + [f"{_fmt(mats[c][0][cy])} ± {_fmt(mats[c][1][cy], 2)}" for c in groups])
        lines += ["Performance -C of each cycle's parameter set (mean ± std over runs):", ""] + _table(header, rows)

        # ------------------------------------------------------------ frequency curves and ANOVA
        pooled = f"{FREQ_FIRST_CYCLE}-{n_cycles}" if n_cycles >= FREQ_FIRST_CYCLE else f"1-{n_cycles} (fewer than {FREQ_FIRST_CYCLE} cycles)"
        lines += ["## Optimal result frequency curves (Figs. 6, 7 and the other parameters)", "",
                  f"For each run the values chosen in cycles {pooled} are pooled, histogrammed over the "
                  "design points and averaged over the runs.", ""]
        plt = _plt()
        fig, axes = plt.subplots(2, 4, figsize=(20, 8), squeeze=False)
        anova_rows, pair_rows = [], []
        for ax, p in zip(axes.ravel(), params):
            curves = {c: frequency_curves(rs, p, len(grids[p])) for c, rs in groups.items()}
            _fig_frequency(p, grids[p], curves, out / f"freq_{p}.png")
            _fig_frequency(p, grids[p], curves, None, ax=ax)
            if len(curves) >= 2:
                all_p, pairs = pointwise_anova(curves)
                sig = int(np.sum(all_p < ANOVA_P))
                anova_rows.append([p, str(len(grids[p])), str(sig),
                                   ", ".join(_fmt(g, 3) for g, pv in zip(grids[p], all_p) if pv < ANOVA_P) or "-"])
                for (a, b), pv in pairs.items():
                    pair_rows.append([p, f"{a} vs {b}", f"{int(np.sum(pv < ANOVA_P))}/{len(grids[p])}"])
        axes.ravel()[0].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "freq_all.png", dpi=100)
        plt.close(fig)
        lines += ["![frequency curves, all parameters](freq_all.png)", "",
                  "Fig. 6 (N): ![N](freq_N.png) Fig. 7 (P): ![P](freq_P.png)", ""]
        lines += ["Per-parameter figures: " + ", ".join(f"[{p}](freq_{p}.png)" for p in params), ""]
        if anova_rows:
            lines += [f"### Pointwise one-way ANOVA between conditions (p < {ANOVA_P})", "",
                      "At every design point, the runs' frequencies of the conditions are compared "
                      "(scipy.stats.f_oneway; constant data: significant iff the means differ).", ""]
            lines += _table(["parameter", "design points", "significant points (all conditions)", "where"], anova_rows)
            lines += ["Significant points per pair of conditions:", ""]
            lines += _table(["parameter", "pair", "significant points"], pair_rows)

        # ------------------------------------------------------------ final sets
        lines += ["## Final optimised parameter sets", ""]
        for cond, rs in by_cond.items():
            rows = []
            for r in rs:
                last = r["cycles"][-1]
                ev = last.get("eval")
                rows.append([str(r["run"]), str(last["cycle"])] + [_fmt(last["params"][p], 3) for p in params]
                            + [_fmt(ev["mean_C"]) if ev else "-", _fmt(ev["std_C"], 3) if ev else "-"])
            lines += [f"### {cond}", ""] + _table(["run", "cycle"] + params + ["cost C", "std C"], rows)

    # ---------------------------------------------------------------- controllers
    ctrls = list(dict.fromkeys(c.get("controller", "ld") for c in cfg["conditions"]))
    if len(ctrls) > 1:
        lines += ["## Controllers compared (LD, flock centring only, boids)", "",
                  "Each controller optimised with the same racing method and budget rules, finished runs only. "
                  "Final-cycle cost (mean ± std over runs, the number of runs in brackets), and the one-way ANOVA "
                  f"of each other controller's final costs against LD's (runs as samples; * = p < {ANOVA_P}):", ""]
        bases = []
        for rs in by_cond.values():
            if rs[0]["base_condition"] not in bases:
                bases.append(rs[0]["base_condition"])
        rows = []
        plt = _plt()
        fig, axes = plt.subplots(2, len(bases), figsize=(5 * len(bases), 7), squeeze=False)
        cycles = np.arange(n_cycles + 1)
        for col, base in enumerate(bases):
            top, zoom = axes[0, col], axes[1, col]
            finals: Dict[str, np.ndarray] = {}
            for ctrl in ctrls:
                rs = [[r for r in rs if r["done"]] for rs in by_cond.values()
                      if rs[0]["base_condition"] == base and rs[0]["controller"] == ctrl]
                if not rs or not rs[0]:
                    continue
                m = _perf_matrix(rs[0], n_cycles)
                mean, std = _nanmean_std(m)
                top.errorbar(cycles, -mean, yerr=std, marker="o", ms=3, capsize=2, label=ctrl)
                zoom.errorbar(cycles[1:], -mean[1:], yerr=std[1:], marker="o", ms=3, capsize=2, label=ctrl)
                final = -m[:, -1]
                finals[ctrl] = final[~np.isnan(final)]
            rows.append([base] + [_mean_std_n(finals[c]) if c in finals else "-" for c in ctrls]
                        + [_p_against(finals, ctrls[0], c) for c in ctrls[1:]])
            top.set_title(base)
            zoom.set_title(f"{base}, cycles 1-{n_cycles}")
            for ax in (top, zoom):
                ax.set_xlabel("cycle")
                ax.set_ylabel("cost C (mean ± std over runs)")
                ax.grid(alpha=0.3)
                ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "controllers.png", dpi=110)
        plt.close(fig)
        lines += _table(["condition"] + ctrls + [f"p, {c} vs {ctrls[0]}" for c in ctrls[1:]], rows)
        lines += ["![controllers](controllers.png)", ""]

    # ---------------------------------------------------------------- baselines
    if baselines:
        lines += ["## Racing against Optuna TPE and random search at equal trial budgets", "",
                  "Each suggestion of a baseline is a full parameter set on the same grids, scored by the mean "
                  f"cost of {baselines[0].get('trials_per_suggestion')} trials; both baselines start from the "
                  "racing run's random initial set. The curves show the evaluated cost "
                  f"({cfg['eval_trials']} trials, not counted in any budget) of each method's current choice "
                  "(racing: the cycle's set; baselines: the best suggestion so far) against optimisation trials "
                  "used, averaged over runs.", ""]
        curves: Dict[str, Dict[str, Tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
        rows = []
        methods = ["race"] + [m for m in ("tpe", "random") if any(b["method"] == m for b in baselines)]
        names = {"race": "racing", "tpe": "Optuna TPE", "random": "random search"}
        for cond, rs in by_cond.items():
            if not any(b["condition"] == cond for b in baselines):
                continue
            per_method: Dict[str, List[List[Tuple[float, float]]]] = {"race": []}
            for r in rs:
                if r["done"]:
                    per_method["race"].append([(c["cum_race_trials"], c["eval"]["mean_C"]) for c in r["cycles"] if c.get("eval")])
            for b in baselines:
                if b["condition"] == cond and b["done"]:
                    per_method.setdefault(b["method"], []).append([(e["trials"], e["stats"]["mean_C"]) for e in b["evals"]])
            xmax = max((p[0] for runs in per_method.values() for pts in runs for p in pts), default=0)
            if xmax <= 0:
                continue
            grid = np.linspace(0, xmax, 200)
            curves[cond] = {}
            finals: Dict[str, np.ndarray] = {}
            for method in methods:
                runs_pts = [pts for pts in per_method.get(method, []) if pts]
                if not runs_pts:
                    continue
                m = np.array([_step_curve(pts, grid) for pts in runs_pts])
                mean, std = _nanmean_std(m)
                curves[cond][method] = (grid, mean, std)
                finals[method] = np.array([sorted(pts)[-1][1] for pts in runs_pts])
            rows.append([cond] + [_mean_std_n(finals[m]) if m in finals else "-" for m in methods]
                        + [_p_against(finals, "race", m) for m in methods[1:]])
        if curves:
            _fig_budget(curves, out / "baselines.png")
            lines += _table(["condition"] + [names[m] for m in methods] + [f"p, {names[m]} vs racing" for m in methods[1:]], rows)
            lines += ["Final evaluated cost at the end of the budget (mean ± std over finished runs, their number in "
                      f"brackets); p: one-way ANOVA against racing, runs as samples (* = p < {ANOVA_P}).", "",
                      "![racing vs baselines](baselines.png)", ""]

    lines += ["## Experiment file", "", "```yaml", meta["yaml"].rstrip(), "```", ""]
    md = out / "report.md"
    md.write_text("\n".join(lines), encoding="utf-8")
    return md
