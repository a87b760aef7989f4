"""The 8 tunable LD parameters (paper Table I): names, units, bounds, design grids, validation."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Mapping

import numpy as np

PARAM_NAMES: tuple[str, ...] = ("V", "N", "C", "M", "K0", "K1", "K2", "P")

PARAM_DESCRIPTIONS: dict[str, str] = {
    "V": "desired forward speed (m/s)",
    "N": "maximum number of neighbours used (count, integer)",
    "C": "desired inter-agent distance, the cushion (m)",
    "M": "maximum range of the range/bearing sensor (m)",
    "K0": "turn gain: wheel-speed difference per radian of heading error (m/s/rad)",
    "K1": "weight of the CoM direction against the dCoM direction (-)",
    "K2": "speed gain on the CoM distance ahead (-)",
    "P": "strength of the goal attraction (m)",
}

PARAM_BOUNDS: dict[str, tuple[float, float]] = {
    "V": (0.05, 0.30),
    "N": (0.0, 9.0),
    "C": (0.3, 1.5),
    "M": (0.5, 3.0),
    "K0": (0.01, 0.20),
    "K1": (0.0, 4.0),
    "K2": (0.0, 2.0),
    "P": (0.1, 3.0),
}

DEFAULT_GRIDS: dict[str, tuple[float, ...]] = {
    "V": (0.05, 0.10, 0.15, 0.20, 0.25, 0.30),
    "N": tuple(float(n) for n in range(10)),
    "C": (0.3, 0.5, 0.7, 0.9, 1.1, 1.3, 1.5),
    "M": (0.5, 1.0, 1.5, 2.0, 2.5, 3.0),
    "K0": (0.01, 0.03, 0.05, 0.08, 0.11, 0.15, 0.20),
    "K1": (0.0, 0.5, 1.0, 2.0, 3.0, 4.0),
    "K2": (0.0, 0.25, 0.5, 1.0, 1.5, 2.0),
    "P": (0.1, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0),
}


class ParameterError(ValueError):
    """A parameter value is missing, not finite, of the wrong type or out of its range."""


def validate_value(name: str, value: Any) -> float:
    """Return ``value`` as a float if it is a valid value of parameter ``name``, else raise."""
    if name not in PARAM_BOUNDS:
        raise ParameterError(f"unknown LD parameter '{name}' (known: {', '.join(PARAM_NAMES)})")
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"LD parameter {name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ParameterError(f"LD parameter {name} must be finite, got {number}")
    low, high = PARAM_BOUNDS[name]
    if not low <= number <= high:
        raise ParameterError(f"LD parameter {name}={number} is outside [{low}, {high}] ({PARAM_DESCRIPTIONS[name]})")
    if name == "N" and number != round(number):
        raise ParameterError(f"LD parameter N must be an integer count, got {number}")
    return number


@dataclass(frozen=True)
class LDParams:
    """One LD parameter vector; every field is validated on construction."""

    V: float = 0.20
    N: float = 4.0
    C: float = 0.7
    M: float = 2.0
    K0: float = 0.05
    K1: float = 1.0
    K2: float = 0.5
    P: float = 1.0

    def __post_init__(self) -> None:
        for spec in fields(self):
            object.__setattr__(self, spec.name, validate_value(spec.name, getattr(self, spec.name)))

    @classmethod
    def default(cls) -> "LDParams":
        """Return the default parameter vector."""
        return cls()

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> "LDParams":
        """Build from a mapping of parameter name to value; missing names keep their defaults."""
        if not isinstance(values, Mapping):
            raise ParameterError(f"LD parameters must be a mapping of name to value, got {type(values).__name__}")
        unknown = sorted(set(values) - set(PARAM_NAMES))
        if unknown:
            raise ParameterError(f"unknown LD parameter(s) {', '.join(map(str, unknown))} "
                                 f"(known: {', '.join(PARAM_NAMES)})")
        return cls(**dict(values))

    @classmethod
    def from_array(cls, values: np.ndarray) -> "LDParams":
        """Build from float64[8] in PARAM_NAMES order."""
        return cls(**{name: float(v) for name, v in zip(PARAM_NAMES, values)})

    def as_array(self) -> np.ndarray:
        """Return the parameters as float64[8] in PARAM_NAMES order."""
        return np.array([getattr(self, name) for name in PARAM_NAMES], dtype=np.float64)

    def as_dict(self) -> dict[str, float]:
        """Return the parameters as a mapping of name to value."""
        return asdict(self)

    def replace(self, **changes: float) -> "LDParams":
        """Return a copy with some parameters changed (validated)."""
        return replace(self, **changes)


def load_params_yaml(path: str) -> LDParams:
    """Read an LD parameter file: a YAML mapping of parameter name to value."""
    from pathlib import Path

    from flocking_core.checks import ModelError, read_yaml

    try:
        data = read_yaml(Path(path))
    except ModelError as error:
        raise ParameterError(f"parameter file: {error}") from None
    if data is None:
        data = {}
    try:
        return LDParams.from_mapping(data)
    except ParameterError as error:
        raise ParameterError(f"{path}: {error}") from None
