"""Experiment YAML: loading and validation (everything is checked before any trial runs).

The design grids are ``flocking_core.ld.params.DEFAULT_GRIDS`` unless the file overrides them.
Every error names the offending field. See ``experiments/paper.yaml`` for a commented example.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Union

from flocking_core.checks import ModelError, parse_yaml
from flocking_core.ld import law
from flocking_core.ld.params import DEFAULT_GRIDS, PARAM_NAMES, LDParams
from flocking_core.trial.spec import TrialSpec
from flocking_core.trial.task import TIMEOUT_COSTS

from . import experiment_checks as check
from .experiment import BASELINE_METHODS, BaselineConfig, Condition, Experiment, ExperimentError
from .race import ETA_RULES

EXPERIMENTS_DIR = Path(__file__).resolve().parent / "experiments"
CONTROLLERS = tuple(law.CONTROLLERS)  # the controller names, LD first

_TOP_KEYS = {
    "name", "description", "seed", "runs", "timeout", "optimizer", "conditions",
    "controllers", "grids", "baselines", "runner", "task",
}
_OPT_KEYS = {"cycles", "eta", "gamma", "epsilon", "max_iterations", "eval_trials", "quantile", "eta_rule", "escape",
             "escape_candidates", "escape_trials"}
_COND_KEYS = {"name", "world", "theta", "controller"}
_BASE_KEYS = {"methods", "budget", "trials_per_suggestion", "batch", "checkpoints", "controllers"}
_RUNNER_KEYS = {"chunk_size", "lookahead"}
_TASK_KEYS = {"timeout_cost"}


def list_experiments() -> list[str]:
    """Return the names of the experiments shipped with the package."""
    return sorted(p.stem for p in EXPERIMENTS_DIR.glob("*.yaml"))


def load_experiment(name_or_path: Union[str, Path]) -> Experiment:
    """Load a shipped experiment by name (``paper``, ``smoke``, ...) or a YAML file by path."""
    text_name = str(name_or_path)
    path = Path(text_name)
    if not path.is_file():
        shipped = EXPERIMENTS_DIR / f"{text_name}.yaml"
        if not shipped.is_file():
            raise ExperimentError(
                f"no experiment '{text_name}': not a file, and not one of the shipped experiments "
                f"({', '.join(list_experiments())})"
            )
        path = shipped
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ExperimentError(f"cannot read experiment file {path}: {err.strerror}") from None
    except UnicodeDecodeError:
        raise ExperimentError(f"{path}: not UTF-8 text") from None
    try:
        data = parse_yaml(text, str(path))
    except ModelError as err:
        raise ExperimentError(str(err)) from None
    return experiment_from_dict(data, source=str(path), yaml_text=text, base_dir=path.parent)


def experiment_from_dict(
    data: Any, source: str = "<dict>", yaml_text: str = "", base_dir: Optional[Path] = None
) -> Experiment:
    """Validate a parsed experiment mapping; raises ExperimentError naming the field."""
    data = check.mapping(data, source, "top level")
    check.check_keys(data, _TOP_KEYS, source, "top level")
    for required in ("name", "seed", "conditions"):
        if required not in data:
            raise check.fail(source, required, "missing (required)")
    name = check.name(data["name"], source, "name")
    description = str(data.get("description", ""))
    seed = check.integer(data["seed"], source, "seed", 0, 2**63 - 1)
    runs = check.integer(data.get("runs", 10), source, "runs", 1)
    timeout = check.number(data.get("timeout", 600.0), source, "timeout")
    if timeout <= 0:
        raise check.fail(source, "timeout", f"must be > 0 s, got {timeout}")
    optimizer = _optimizer(data, source)
    controllers = _controllers(data, source)
    conditions = _conditions(data, controllers, timeout, source, base_dir)
    grids = _grids(data, source)
    baselines = _baselines(data, controllers, source)
    runner = _runner(data, source)
    return Experiment(name=name, description=description, seed=seed, runs=runs, timeout=timeout,
                      conditions=conditions, grids=grids, baselines=baselines, source=source,
                      yaml_text=yaml_text, timeout_cost=_timeout_cost(data, source), **optimizer, **runner)


def _timeout_cost(data: Mapping[str, Any], source: str) -> str:
    """Return the ``task`` section's ``timeout_cost`` (default "paper": eq. 1 alone; see ``task.timeout_charge``)."""
    task = check.mapping(data.get("task", {}) or {}, source, "task")
    check.check_keys(task, _TASK_KEYS, source, "task")
    rule = task.get("timeout_cost", "paper")
    if rule not in TIMEOUT_COSTS:
        raise check.fail(source, "task.timeout_cost", f"expected one of {', '.join(TIMEOUT_COSTS)}, got {rule!r}")
    return str(rule)


def _optimizer(data: Mapping[str, Any], source: str) -> dict[str, Any]:
    """Return the racing parameters of the ``optimizer`` section (defaults of the paper)."""
    opt = check.mapping(data.get("optimizer", {}) or {}, source, "optimizer")
    check.check_keys(opt, _OPT_KEYS, source, "optimizer")
    cycles = check.integer(opt.get("cycles", 10), source, "optimizer.cycles", 1)
    eta = check.open_unit(opt.get("eta", 0.05), source, "optimizer.eta")
    gamma = check.open_unit(opt.get("gamma", 0.05), source, "optimizer.gamma")
    epsilon = check.integer(opt.get("epsilon", 10), source, "optimizer.epsilon", 2)
    max_iter = check.integer(opt.get("max_iterations", 60), source, "optimizer.max_iterations", 1)
    if max_iter < epsilon + 1:
        raise check.fail(source, "optimizer.max_iterations", f"must be >= epsilon + 1 = {epsilon + 1}, got {max_iter}")
    eval_trials = check.integer(opt.get("eval_trials", 30), source, "optimizer.eval_trials", 1)
    quantile = opt.get("quantile", "fast")
    if quantile not in ("fast", "scipy"):
        raise check.fail(source, "optimizer.quantile", f"expected 'fast' or 'scipy', got {quantile!r}")
    return {"cycles": cycles, "eta": eta, "gamma": gamma, "epsilon": epsilon, "max_iterations": max_iter,
            "eval_trials": eval_trials, "quantile": quantile, **_variants(opt, source)}


def _variants(opt: Mapping[str, Any], source: str) -> dict[str, Any]:
    """Return the method variants of the ``optimizer`` section (defaults: the paper's method)."""
    eta_rule = opt.get("eta_rule", "literal")
    if eta_rule not in ETA_RULES:
        raise check.fail(source, "optimizer.eta_rule", f"expected one of {', '.join(ETA_RULES)}, got {eta_rule!r}")
    escape = opt.get("escape", "none")
    if escape not in ("none", "restart"):
        raise check.fail(source, "optimizer.escape", f"expected 'none' or 'restart', got {escape!r}")
    candidates = check.integer(opt.get("escape_candidates", 8), source, "optimizer.escape_candidates", 1)
    trials = check.integer(opt.get("escape_trials", 10), source, "optimizer.escape_trials", 2)
    return {"eta_rule": eta_rule, "escape": escape, "escape_candidates": candidates, "escape_trials": trials}


def _controllers(data: Mapping[str, Any], source: str) -> list[str]:
    """Return the controllers every condition is optimised for (``controllers``, default LD only)."""
    raw = data.get("controllers", ["ld"])
    if not isinstance(raw, list) or not raw:
        raise check.fail(source, "controllers", f"expected a non-empty list out of {list(CONTROLLERS)}, got {raw!r}")
    controllers: list[str] = []
    for i, c in enumerate(raw):
        if c not in CONTROLLERS:
            raise check.fail(source, f"controllers[{i}]", f"unknown controller {c!r} (known: {', '.join(CONTROLLERS)})")
        if c in controllers:
            raise check.fail(source, f"controllers[{i}]", f"controller {c!r} listed twice")
        controllers.append(c)
    return controllers


def _file_conditions(data: Mapping[str, Any], source: str, base_dir: Optional[Path]) -> list[Condition]:
    """Return the conditions as written in the file (controller "" when the file names none)."""
    raw_list = data["conditions"]
    if not isinstance(raw_list, list) or not raw_list:
        raise check.fail(source, "conditions", "expected a non-empty list of conditions")
    base: list[Condition] = []
    worlds_checked: dict[str, str] = {}
    for i, raw in enumerate(raw_list):
        where = f"conditions[{i}]"
        raw = check.mapping(raw, source, where)
        check.check_keys(raw, _COND_KEYS, source, where)
        for required in ("name", "world"):
            if required not in raw:
                raise check.fail(source, f"{where}.{required}", "missing (required)")
        cname = check.name(raw["name"], source, f"{where}.name")
        world = raw["world"]
        if world not in worlds_checked:
            worlds_checked[world] = check.world(world, source, f"{where}.world", base_dir)
        theta = check.theta(raw.get("theta", 0.0), source, f"{where}.theta")
        ctrl = raw.get("controller")
        if ctrl is not None and ctrl not in CONTROLLERS:
            raise check.fail(source, f"{where}.controller",
                             f"unknown controller {ctrl!r} (known: {', '.join(CONTROLLERS)})")
        base.append(Condition(cname, worlds_checked[world], theta, ctrl or "", cname))
    return base


def _conditions(data: Mapping[str, Any], controllers: Sequence[str], timeout: float, source: str,
                base_dir: Optional[Path]) -> tuple[Condition, ...]:
    """Return every condition once per controller (named ``<name>-<controller>`` but for LD)."""
    base = _file_conditions(data, source, base_dir)
    conditions: list[Condition] = []
    for ctrl in controllers:
        for c in base:
            if c.controller and c.controller != ctrl:
                continue
            full = c.name if ctrl == "ld" else f"{c.name}-{ctrl}"
            conditions.append(Condition(full, c.world, c.theta, c.controller or ctrl, c.name))
    _check_specs(conditions, timeout, source)
    names = [c.name for c in conditions]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise check.fail(source, "conditions", f"duplicate condition name(s): {', '.join(dupes)}")
    return tuple(conditions)


def _check_specs(conditions: Sequence[Condition], timeout: float, source: str) -> None:
    """Build one engine TrialSpec per condition, so engine-side limits fail here, not mid-run."""
    for c in conditions:
        try:
            TrialSpec(params=LDParams.default(), theta=c.theta, seed=0, timeout=timeout, controller=c.controller)
        except ValueError as err:
            raise check.fail(source, f"condition {c.name}", f"the batch engine rejects its trials: {err}") from None


def _grids(data: Mapping[str, Any], source: str) -> dict[str, tuple[float, ...]]:
    """Return the design grids: DEFAULT_GRIDS, overridden per parameter by the ``grids`` section."""
    grids = {k: tuple(float(x) for x in DEFAULT_GRIDS[k]) for k in PARAM_NAMES}
    grids_raw = check.mapping(data.get("grids") or {}, source, "grids")
    for pname, value in grids_raw.items():
        if pname not in PARAM_NAMES:
            raise check.fail(source, f"grids.{pname}", f"unknown parameter '{pname}' (known: {', '.join(PARAM_NAMES)})")
        grids[pname] = check.grid(pname, value, source, f"grids.{pname}")
    return grids


def _baseline_methods(b: Mapping[str, Any], source: str) -> tuple[str, ...]:
    """Return the baseline methods (default: all of BASELINE_METHODS), each listed once."""
    methods = b.get("methods", list(BASELINE_METHODS))
    if not isinstance(methods, list) or not methods:
        raise check.fail(source, "baselines.methods", f"expected a non-empty list out of {list(BASELINE_METHODS)}")
    for i, m in enumerate(methods):
        if m not in BASELINE_METHODS:
            raise check.fail(source, f"baselines.methods[{i}]",
                             f"unknown method {m!r} (known: {', '.join(BASELINE_METHODS)})")
    if len(set(methods)) != len(methods):
        raise check.fail(source, "baselines.methods", "a method is listed twice")
    return tuple(methods)


def _baseline_controllers(b: Mapping[str, Any], controllers: Sequence[str], source: str) -> tuple[str, ...]:
    """Return the controllers whose conditions get baselines (empty: all the experiment's)."""
    raw = b.get("controllers", list(controllers))
    if not isinstance(raw, list) or not raw:
        raise check.fail(source, "baselines.controllers",
                         f"expected a non-empty list out of {controllers}, got {raw!r}")
    for i, c in enumerate(raw):
        if c not in controllers:
            raise check.fail(source, f"baselines.controllers[{i}]",
                             f"controller {c!r} is not one of the experiment's controllers ({', '.join(controllers)})")
    return () if set(raw) == set(controllers) else tuple(c for c in controllers if c in raw)


def _baselines(data: Mapping[str, Any], controllers: list[str], source: str) -> Optional[BaselineConfig]:
    """Return the ``baselines`` section, or None when the file has none."""
    if data.get("baselines") is None:
        return None
    b = check.mapping(data["baselines"], source, "baselines")
    check.check_keys(b, _BASE_KEYS, source, "baselines")
    methods = _baseline_methods(b, source)
    budget_raw = b.get("budget", "match")
    budget: Union[int, str] = "match"
    if budget_raw != "match":
        budget = check.integer(budget_raw, source, "baselines.budget", 1)
    tps = check.integer(b.get("trials_per_suggestion", 5), source, "baselines.trials_per_suggestion", 1)
    batch = check.integer(b.get("batch", 8), source, "baselines.batch", 1)
    checkpoints = check.integer(b.get("checkpoints", 10), source, "baselines.checkpoints", 1)
    return BaselineConfig(methods, budget, tps, batch, checkpoints, _baseline_controllers(b, controllers, source))


def _runner(data: Mapping[str, Any], source: str) -> dict[str, Any]:
    """Return the ``runner`` section: chunk size and lookahead (0 = "auto")."""
    runner = check.mapping(data.get("runner", {}) or {}, source, "runner")
    check.check_keys(runner, _RUNNER_KEYS, source, "runner")
    chunk_size = check.integer(runner.get("chunk_size", 2048), source, "runner.chunk_size", 1)
    lookahead_raw = runner.get("lookahead", 1)
    lookahead = 0 if lookahead_raw == "auto" else check.integer(lookahead_raw, source, "runner.lookahead", 1)
    return {"chunk_size": chunk_size, "lookahead": lookahead}
