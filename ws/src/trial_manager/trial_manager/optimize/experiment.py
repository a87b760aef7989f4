"""Experiment YAML: loading and validation (everything is checked before any trial runs).

An experiment file names the conditions (world, failure rate theta, controller), the number of
runs, the racing parameters (eta, gamma, epsilon, iteration cap, evaluation trials, cycles), the
design grids (``ld_flocking.params.DEFAULT_GRIDS`` unless overridden), an experiment seed and,
optionally, the Optuna / random-search baselines. Every error names the offending field.
See ``experiments/paper.yaml`` for a commented example.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import yaml

__all__ = [
    "ExperimentError",
    "Condition",
    "BaselineConfig",
    "Experiment",
    "load_experiment",
    "experiment_from_dict",
    "list_experiments",
    "EXPERIMENTS_DIR",
    "CONTROLLERS",
]

EXPERIMENTS_DIR = Path(__file__).resolve().parent.parent / "experiments"
CONTROLLERS: Tuple[str, ...] = ("ld", "centring", "boids")
BASELINE_METHODS: Tuple[str, ...] = ("tpe", "random")
_NAME_RE = re.compile(r"^[A-Za-z0-9_.+-]+$")

_TOP_KEYS = {
    "name", "description", "seed", "runs", "timeout", "optimizer", "conditions",
    "controllers", "grids", "baselines", "runner",
}
_OPT_KEYS = {"cycles", "eta", "gamma", "epsilon", "max_iterations", "eval_trials", "quantile"}
_COND_KEYS = {"name", "world", "theta", "controller"}
_BASE_KEYS = {"methods", "budget", "trials_per_suggestion", "batch", "checkpoints", "controllers"}
_RUNNER_KEYS = {"chunk_size", "lookahead"}


class ExperimentError(ValueError):
    """The experiment file is unreadable or invalid; the message names the file and field."""


@dataclass(frozen=True)
class Condition:
    """One experimental condition: a world, a failure rate theta (per robot per second) and a
    controller. ``name`` is unique within the experiment (e.g. ``Obs1F`` or ``Obs1F-boids``)."""

    name: str
    world: str
    theta: float
    controller: str = "ld"
    base_name: str = ""


@dataclass(frozen=True)
class BaselineConfig:
    """Optuna TPE / random search over the same grids.

    budget: trials per run (an int), or "match" = the trials the racing run of the same
    (condition, run) used. Each suggestion is scored by the mean cost of ``trials_per_suggestion``
    trials; ``batch`` suggestions are asked at once; the incumbent is evaluated with ``eval_trials``
    trials at ``checkpoints`` evenly spaced budgets ("match": at the racing run's cycle ends).
    ``controllers``: the controllers whose conditions get baselines (empty = all of them).
    """

    methods: Tuple[str, ...]
    budget: Union[int, str]
    trials_per_suggestion: int = 5
    batch: int = 8
    checkpoints: int = 10
    controllers: Tuple[str, ...] = ()

    def applies_to(self, condition: "Condition") -> bool:
        """Whether ``condition`` gets baseline runs."""
        return not self.controllers or condition.controller in self.controllers


@dataclass(frozen=True)
class Experiment:
    """A validated experiment; times in simulated seconds."""

    name: str
    description: str
    seed: int
    runs: int
    timeout: float
    cycles: int
    eta: float
    gamma: float
    epsilon: int
    max_iterations: int
    eval_trials: int
    conditions: Tuple[Condition, ...]
    grids: Dict[str, Tuple[float, ...]]
    baselines: Optional[BaselineConfig] = None
    quantile: str = "fast"  # studentized range quantile: "fast" quadrature or "scipy" (tukey.py)
    chunk_size: int = 2048  # most trials per engine call (does not change results)
    lookahead: int = 1  # race iterations per block after epsilon; 0 = auto (does not change results)
    source: str = "<dict>"
    yaml_text: str = ""

    def condition(self, name: str) -> Condition:
        """The condition called ``name`` (ExperimentError if none)."""
        for c in self.conditions:
            if c.name == name:
                return c
        raise ExperimentError(
            f"experiment '{self.name}' has no condition '{name}' (has: {', '.join(c.name for c in self.conditions)})"
        )

    def resolved(self) -> dict:
        """Everything that determines results, as plain JSON-ready data."""
        return {
            "name": self.name,
            "seed": self.seed,
            "runs": self.runs,
            "timeout": self.timeout,
            "cycles": self.cycles,
            "eta": self.eta,
            "gamma": self.gamma,
            "epsilon": self.epsilon,
            "max_iterations": self.max_iterations,
            "eval_trials": self.eval_trials,
            "quantile": self.quantile,
            "conditions": [
                {"name": c.name, "world": c.world, "theta": c.theta, "controller": c.controller, "base_name": c.base_name}
                for c in self.conditions
            ],
            "grids": {k: list(v) for k, v in self.grids.items()},
            "baselines": None if self.baselines is None else {
                "methods": list(self.baselines.methods),
                "budget": self.baselines.budget,
                "trials_per_suggestion": self.baselines.trials_per_suggestion,
                "batch": self.baselines.batch,
                "checkpoints": self.baselines.checkpoints,
                **({"controllers": list(self.baselines.controllers)} if self.baselines.controllers else {}),
            },
        }

    def config_hash(self) -> str:
        """Hash of ``resolved()``: a results store refuses to mix different experiments."""
        blob = json.dumps(self.resolved(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def list_experiments() -> List[str]:
    """Names of the experiments shipped with the package."""
    return sorted(p.stem for p in EXPERIMENTS_DIR.glob("*.yaml"))


def load_experiment(name_or_path: Union[str, Path]) -> Experiment:
    """Load a shipped experiment by name (``paper``, ``smoke``, ...) or a YAML file by path."""
    text_name = str(name_or_path)
    path = Path(text_name)
    if not path.is_file():
        shipped = EXPERIMENTS_DIR / f"{text_name}.yaml"
        if shipped.is_file():
            path = shipped
        else:
            raise ExperimentError(
                f"no experiment '{text_name}': not a file, and not one of the shipped experiments "
                f"({', '.join(list_experiments())})"
            )
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ExperimentError(f"cannot read experiment file {path}: {err.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ExperimentError(f"{path}: not valid YAML: {err}") from None
    return experiment_from_dict(data, source=str(path), yaml_text=text, base_dir=path.parent)


# --------------------------------------------------------------------------- field checks


def _fail(source: str, where: str, msg: str) -> "ExperimentError":
    return ExperimentError(f"{source}: {where}: {msg}")


def _check_keys(data: Mapping[str, Any], allowed: set, source: str, where: str) -> None:
    unknown = sorted(set(map(str, data)) - allowed)
    if unknown:
        raise _fail(source, where, f"unknown field(s) {', '.join(unknown)} (allowed: {', '.join(sorted(allowed))})")


def _mapping(value: Any, source: str, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(source, where, f"expected a mapping, got {type(value).__name__}")
    return value


def _int(value: Any, source: str, where: str, low: int, high: Optional[int] = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(source, where, f"expected an integer, got {value!r}")
    if value < low or (high is not None and value > high):
        rng = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise _fail(source, where, f"must be {rng}, got {value}")
    return int(value)


def _float(value: Any, source: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(source, where, f"expected a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise _fail(source, where, f"must be finite, got {number}")
    return number


def _open_unit(value: Any, source: str, where: str) -> float:
    number = _float(value, source, where)
    if not 0.0 < number < 1.0:
        raise _fail(source, where, f"must lie in the open interval (0, 1), got {number}")
    return number


def _name(value: Any, source: str, where: str) -> str:
    if not isinstance(value, str) or not _NAME_RE.match(value):
        raise _fail(source, where, f"expected a name of letters, digits and _ . + -, got {value!r}")
    return value


def _check_world(world: Any, source: str, where: str, base_dir: Optional[Path]) -> str:
    """A world name (obs1, obs2, real) or a path to a world YAML; loaded once to validate it."""
    from swarm_sim.world import load_world

    if not isinstance(world, str) or not world:
        raise _fail(source, where, f"expected a world name or path, got {world!r}")
    resolved = world
    if base_dir is not None and ("/" in world or world.endswith((".yaml", ".yml"))):
        candidate = (base_dir / world)
        if candidate.is_file():
            resolved = str(candidate.resolve())
    try:
        load_world(resolved)
    except Exception as err:  # WorldError, FileNotFoundError, ...: report as a field error
        raise _fail(source, where, f"unknown or invalid world {world!r}: {err}") from None
    return resolved


def _grid(name: str, value: Any, source: str, where: str) -> Tuple[float, ...]:
    """A grid: a list of values, or {min, max, points} (linear), inside PARAM_BOUNDS, increasing."""
    from ld_flocking.params import PARAM_BOUNDS, validate_value

    if isinstance(value, Mapping):
        _check_keys(value, {"min", "max", "points"}, source, where)
        for k in ("min", "max", "points"):
            if k not in value:
                raise _fail(source, where, f"a linear grid needs min, max and points; '{k}' is missing")
        lo = _float(value["min"], source, f"{where}.min")
        hi = _float(value["max"], source, f"{where}.max")
        pts = _int(value["points"], source, f"{where}.points", 1)
        values = [lo] if pts == 1 else [float(x) for x in _linspace(lo, hi, pts)]
        if name == "N":
            values = [float(round(v)) for v in values]
    elif isinstance(value, (list, tuple)):
        values = [_float(v, source, f"{where}[{i}]") for i, v in enumerate(value)]
    else:
        raise _fail(source, where, f"expected a list of values or {{min, max, points}}, got {value!r}")
    if not values:
        raise _fail(source, where, "the grid is empty: give at least one design point")
    lo_b, hi_b = PARAM_BOUNDS[name]
    for i, v in enumerate(values):
        try:
            validate_value(name, v)
        except ValueError as err:
            raise _fail(source, f"{where}[{i}]", f"{v} is not a valid design point ({err}; bounds [{lo_b}, {hi_b}])") from None
    if any(b <= a for a, b in zip(values, values[1:])):
        raise _fail(source, where, f"design points must be strictly increasing, got {values}")
    return tuple(values)


def _linspace(lo: float, hi: float, n: int) -> List[float]:
    return [round(lo + (hi - lo) * i / (n - 1), 12) for i in range(n)]


def _theta(value: Any, source: str, where: str) -> float:
    """theta per robot per failure period, in [0, 1]; "F" = the F condition's default
    (``trial_manager.task.F_DEFAULT_THETA``), "NF" = 0."""
    if value == "F":
        from trial_manager.task import F_DEFAULT_THETA

        return float(F_DEFAULT_THETA)
    if value == "NF":
        return 0.0
    number = _float(value, source, where)
    if not 0.0 <= number <= 1.0:
        raise _fail(source, where, f"failure probability per robot per second must lie in [0, 1], got {number}")
    return number


def _check_specs(conditions: Sequence[Condition], timeout: float, source: str) -> None:
    """Build one engine TrialSpec per condition, so engine-side limits fail here, not mid-run."""
    from ld_flocking.params import LDParams
    from trial_manager.engine import TrialSpec

    for c in conditions:
        try:
            TrialSpec(params=LDParams.default(), theta=c.theta, seed=0, timeout=timeout, controller=c.controller)
        except ValueError as err:
            raise _fail(source, f"condition {c.name}", f"the batch engine rejects its trials: {err}") from None


# --------------------------------------------------------------------------- the loader


def experiment_from_dict(
    data: Any, source: str = "<dict>", yaml_text: str = "", base_dir: Optional[Path] = None
) -> Experiment:
    """Validate a parsed experiment mapping; raises ExperimentError naming the field."""
    from ld_flocking.params import DEFAULT_GRIDS, PARAM_NAMES

    data = _mapping(data, source, "top level")
    _check_keys(data, _TOP_KEYS, source, "top level")
    for required in ("name", "seed", "conditions"):
        if required not in data:
            raise _fail(source, required, "missing (required)")
    name = _name(data["name"], source, "name")
    description = str(data.get("description", ""))
    seed = _int(data["seed"], source, "seed", 0, 2**63 - 1)
    runs = _int(data.get("runs", 10), source, "runs", 1)
    timeout = _float(data.get("timeout", 600.0), source, "timeout")
    if timeout <= 0:
        raise _fail(source, "timeout", f"must be > 0 s, got {timeout}")

    opt = _mapping(data.get("optimizer", {}) or {}, source, "optimizer")
    _check_keys(opt, _OPT_KEYS, source, "optimizer")
    cycles = _int(opt.get("cycles", 10), source, "optimizer.cycles", 1)
    eta = _open_unit(opt.get("eta", 0.05), source, "optimizer.eta")
    gamma = _open_unit(opt.get("gamma", 0.05), source, "optimizer.gamma")
    epsilon = _int(opt.get("epsilon", 10), source, "optimizer.epsilon", 2)
    max_iter = _int(opt.get("max_iterations", 60), source, "optimizer.max_iterations", 1)
    if max_iter < epsilon + 1:
        raise _fail(source, "optimizer.max_iterations", f"must be >= epsilon + 1 = {epsilon + 1}, got {max_iter}")
    eval_trials = _int(opt.get("eval_trials", 30), source, "optimizer.eval_trials", 1)
    quantile = opt.get("quantile", "fast")
    if quantile not in ("fast", "scipy"):
        raise _fail(source, "optimizer.quantile", f"expected 'fast' or 'scipy', got {quantile!r}")

    controllers_raw = data.get("controllers", ["ld"])
    if not isinstance(controllers_raw, list) or not controllers_raw:
        raise _fail(source, "controllers", f"expected a non-empty list out of {list(CONTROLLERS)}, got {controllers_raw!r}")
    controllers: List[str] = []
    for i, c in enumerate(controllers_raw):
        if c not in CONTROLLERS:
            raise _fail(source, f"controllers[{i}]", f"unknown controller {c!r} (known: {', '.join(CONTROLLERS)})")
        if c in controllers:
            raise _fail(source, f"controllers[{i}]", f"controller {c!r} listed twice")
        controllers.append(c)

    conds_raw = data["conditions"]
    if not isinstance(conds_raw, list) or not conds_raw:
        raise _fail(source, "conditions", "expected a non-empty list of conditions")
    base: List[Condition] = []
    worlds_checked: Dict[str, str] = {}
    for i, raw in enumerate(conds_raw):
        where = f"conditions[{i}]"
        raw = _mapping(raw, source, where)
        _check_keys(raw, _COND_KEYS, source, where)
        for required in ("name", "world"):
            if required not in raw:
                raise _fail(source, f"{where}.{required}", "missing (required)")
        cname = _name(raw["name"], source, f"{where}.name")
        world = raw["world"]
        if world not in worlds_checked:
            worlds_checked[world] = _check_world(world, source, f"{where}.world", base_dir)
        theta = _theta(raw.get("theta", 0.0), source, f"{where}.theta")
        ctrl = raw.get("controller")
        if ctrl is not None and ctrl not in CONTROLLERS:
            raise _fail(source, f"{where}.controller", f"unknown controller {ctrl!r} (known: {', '.join(CONTROLLERS)})")
        base.append(Condition(cname, worlds_checked[world], theta, ctrl or "", cname))
    conditions: List[Condition] = []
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
        raise _fail(source, "conditions", f"duplicate condition name(s): {', '.join(dupes)}")

    grids = {k: tuple(float(x) for x in DEFAULT_GRIDS[k]) for k in PARAM_NAMES}
    grids_raw = data.get("grids") or {}
    grids_raw = _mapping(grids_raw, source, "grids")
    for pname, value in grids_raw.items():
        if pname not in PARAM_NAMES:
            raise _fail(source, f"grids.{pname}", f"unknown parameter '{pname}' (known: {', '.join(PARAM_NAMES)})")
        grids[pname] = _grid(pname, value, source, f"grids.{pname}")

    baselines = None
    if data.get("baselines") is not None:
        b = _mapping(data["baselines"], source, "baselines")
        _check_keys(b, _BASE_KEYS, source, "baselines")
        methods_raw = b.get("methods", list(BASELINE_METHODS))
        if not isinstance(methods_raw, list) or not methods_raw:
            raise _fail(source, "baselines.methods", f"expected a non-empty list out of {list(BASELINE_METHODS)}")
        for i, m in enumerate(methods_raw):
            if m not in BASELINE_METHODS:
                raise _fail(source, f"baselines.methods[{i}]", f"unknown method {m!r} (known: {', '.join(BASELINE_METHODS)})")
        if len(set(methods_raw)) != len(methods_raw):
            raise _fail(source, "baselines.methods", "a method is listed twice")
        budget_raw = b.get("budget", "match")
        if budget_raw == "match":
            budget: Union[int, str] = "match"
        else:
            budget = _int(budget_raw, source, "baselines.budget", 1)
        tps = _int(b.get("trials_per_suggestion", 5), source, "baselines.trials_per_suggestion", 1)
        batch = _int(b.get("batch", 8), source, "baselines.batch", 1)
        checkpoints = _int(b.get("checkpoints", 10), source, "baselines.checkpoints", 1)
        ctrl_raw = b.get("controllers", list(controllers))
        if not isinstance(ctrl_raw, list) or not ctrl_raw:
            raise _fail(source, "baselines.controllers", f"expected a non-empty list out of {controllers}, got {ctrl_raw!r}")
        for i, c in enumerate(ctrl_raw):
            if c not in controllers:
                raise _fail(source, f"baselines.controllers[{i}]",
                            f"controller {c!r} is not one of the experiment's controllers ({', '.join(controllers)})")
        base_ctrls = () if set(ctrl_raw) == set(controllers) else tuple(c for c in controllers if c in ctrl_raw)
        baselines = BaselineConfig(tuple(methods_raw), budget, tps, batch, checkpoints, base_ctrls)

    runner = _mapping(data.get("runner", {}) or {}, source, "runner")
    _check_keys(runner, _RUNNER_KEYS, source, "runner")
    chunk_size = _int(runner.get("chunk_size", 2048), source, "runner.chunk_size", 1)
    lookahead_raw = runner.get("lookahead", 1)
    lookahead = 0 if lookahead_raw == "auto" else _int(lookahead_raw, source, "runner.lookahead", 1)

    return Experiment(
        name=name,
        description=description,
        seed=seed,
        runs=runs,
        timeout=timeout,
        cycles=cycles,
        eta=eta,
        gamma=gamma,
        epsilon=epsilon,
        max_iterations=max_iter,
        eval_trials=eval_trials,
        conditions=tuple(conditions),
        grids=grids,
        baselines=baselines,
        quantile=quantile,
        chunk_size=chunk_size,
        lookahead=lookahead,
        source=source,
        yaml_text=yaml_text,
    )


def select(exp: Experiment, conditions: Optional[Sequence[str]] = None, runs: Optional[int] = None) -> Tuple[List[Condition], int]:
    """The conditions and number of runs a command selects (all by default); errors name the option."""
    conds = list(exp.conditions)
    if conditions:
        conds = [exp.condition(n) for n in conditions]
    n_runs = exp.runs
    if runs is not None:
        if runs < 1 or runs > exp.runs:
            raise ExperimentError(f"--runs must lie in [1, {exp.runs}] for experiment '{exp.name}', got {runs}")
        n_runs = runs
    return conds, n_runs
