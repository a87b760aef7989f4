"""Checks of single fields of an experiment file; every error names the file and the field.

Each check takes the value, ``source`` (the file, or ``<dict>``) and ``where`` (the field, e.g.
``optimizer.eta`` or ``conditions[1].world``) and returns the value in its checked form, or raises
``ExperimentError``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Mapping, Optional

from flocking_core import checks
from flocking_core.ld.params import PARAM_BOUNDS, validate_value
from flocking_core.trial.task import F_DEFAULT_THETA
from flocking_core.world.layout import load_world

from .experiment import ExperimentError

NAME_PATTERN = re.compile(r"^[A-Za-z0-9_.+-]+$")


def fail(source: str, where: str, msg: str) -> ExperimentError:
    """Return the error for field ``where`` of ``source``."""
    return ExperimentError(f"{source}: {where}: {msg}")


def check_keys(data: Mapping[str, Any], allowed: set[str], source: str, where: str) -> None:
    """Refuse fields of ``data`` outside ``allowed``."""
    unknown = sorted(set(map(str, data)) - allowed)
    if unknown:
        raise fail(source, where, f"unknown field(s) {', '.join(unknown)} (allowed: {', '.join(sorted(allowed))})")


def mapping(value: Any, source: str, where: str) -> dict[str, Any]:
    """Return ``value`` if it is a mapping."""
    try:
        return checks.mapping(value, where)
    except checks.ModelError as err:
        raise ExperimentError(f"{source}: {err}") from None


def integer(value: Any, source: str, where: str, low: int, high: Optional[int] = None) -> int:
    """Return ``value`` if it is an integer in [low, high] (no upper bound when ``high`` is None)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise fail(source, where, f"expected an integer, got {value!r}")
    if value < low or (high is not None and value > high):
        bounds = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise fail(source, where, f"must be {bounds}, got {value}")
    return int(value)


def number(value: Any, source: str, where: str) -> float:
    """Return ``value`` as a float if it is a finite number."""
    try:
        return checks.number(value, where)
    except checks.ModelError as err:
        raise ExperimentError(f"{source}: {err}") from None


def open_unit(value: Any, source: str, where: str) -> float:
    """Return ``value`` as a float if it lies in the open interval (0, 1)."""
    x = number(value, source, where)
    if not 0.0 < x < 1.0:
        raise fail(source, where, f"must lie in the open interval (0, 1), got {x}")
    return x


def name(value: Any, source: str, where: str) -> str:
    """Return ``value`` if it is a name of letters, digits and ``_ . + -``."""
    if not isinstance(value, str) or not NAME_PATTERN.match(value):
        raise fail(source, where, f"expected a name of letters, digits and _ . + -, got {value!r}")
    return value


def world(value: Any, source: str, where: str, base_dir: Optional[Path]) -> str:
    """Return a world name (obs1, obs2, real) or the resolved path of a world YAML.

    A relative path is taken relative to ``base_dir`` (the experiment file's folder) when such a
    file exists there; the world is loaded once to validate it.
    """
    if not isinstance(value, str) or not value:
        raise fail(source, where, f"expected a world name or path, got {value!r}")
    resolved = value
    if base_dir is not None and ("/" in value or value.endswith((".yaml", ".yml"))):
        candidate = base_dir / value
        if candidate.is_file():
            resolved = str(candidate.resolve())
    try:
        load_world(resolved)
    except Exception as err:  # WorldError, FileNotFoundError, ...: report as a field error
        raise fail(source, where, f"unknown or invalid world {value!r}: {err}") from None
    return resolved


def _linspace(lo: float, hi: float, n: int) -> list[float]:
    return [round(lo + (hi - lo) * i / (n - 1), 12) for i in range(n)]


def _linear_grid(param: str, value: Mapping[str, Any], source: str, where: str) -> list[float]:
    """Return the points of a linear grid ``{min, max, points}`` (N rounded to integers)."""
    check_keys(value, {"min", "max", "points"}, source, where)
    for k in ("min", "max", "points"):
        if k not in value:
            raise fail(source, where, f"a linear grid needs min, max and points; '{k}' is missing")
    lo = number(value["min"], source, f"{where}.min")
    hi = number(value["max"], source, f"{where}.max")
    pts = integer(value["points"], source, f"{where}.points", 1)
    values = [lo] if pts == 1 else [float(x) for x in _linspace(lo, hi, pts)]
    if param == "N":
        values = [float(round(v)) for v in values]
    return values


def grid(param: str, value: Any, source: str, where: str) -> tuple[float, ...]:
    """Return the design points of LD parameter ``param``: increasing and inside PARAM_BOUNDS.

    ``value`` is a list of values, or ``{min, max, points}`` (evenly spaced).
    """
    if isinstance(value, Mapping):
        values = _linear_grid(param, value, source, where)
    elif isinstance(value, (list, tuple)):
        values = [number(v, source, f"{where}[{i}]") for i, v in enumerate(value)]
    else:
        raise fail(source, where, f"expected a list of values or {{min, max, points}}, got {value!r}")
    if not values:
        raise fail(source, where, "the grid is empty: give at least one design point")
    lo_b, hi_b = PARAM_BOUNDS[param]
    for i, v in enumerate(values):
        try:
            validate_value(param, v)
        except ValueError as err:
            raise fail(source, f"{where}[{i}]",
                       f"{v} is not a valid design point ({err}; bounds [{lo_b}, {hi_b}])") from None
    if any(b <= a for a, b in zip(values, values[1:])):
        raise fail(source, where, f"design points must be strictly increasing, got {values}")
    return tuple(values)


def theta(value: Any, source: str, where: str) -> float:
    """Return theta, the failure probability per robot per failure period, in [0, 1].

    "F" is the F condition's default (``flocking_core.trial.task.F_DEFAULT_THETA``), "NF" is 0.
    """
    if value == "F":
        return float(F_DEFAULT_THETA)
    if value == "NF":
        return 0.0
    x = number(value, source, where)
    if not 0.0 <= x <= 1.0:
        raise fail(source, where, f"failure probability per robot per second must lie in [0, 1], got {x}")
    return x
