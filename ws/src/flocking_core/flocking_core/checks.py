"""Validation helpers for the project's YAML data files (robot models, worlds, experiments).

Every check names where the bad value sits (``file: key[index]``) and raises ``ModelError``.
"""
from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any

import yaml


class ModelError(ValueError):
    """A robot or world file is missing, malformed or describes something impossible."""



def require(data: dict[str, Any], key: str, where: str) -> Any:
    """Return the value of ``key`` in ``data``; ModelError naming ``where`` if it is missing."""
    if key not in data:
        raise ModelError(f"{where}: missing key '{key}'")
    return data[key]


def number(value: Any, where: str, low: float = -math.inf, high: float = math.inf) -> float:
    """``value`` as a finite float in [low, high]; ModelError naming ``where`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelError(f"{where}: expected a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ModelError(f"{where}: must be finite, got {number}")
    if not low <= number <= high:
        raise ModelError(f"{where}: {number} is outside [{low}, {high}]")
    return number


def flag(value: Any, where: str) -> bool:
    """``value`` as a bool (YAML true/false only)."""
    if not isinstance(value, bool):
        raise ModelError(f"{where}: expected true or false, got {value!r}")
    return value


def point(value: Any, where: str) -> tuple[float, float]:
    """``value`` as a finite point (x, y)."""
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ModelError(f"{where}: expected a point [x, y], got {value!r}")
    return (number(value[0], f"{where}[0]"), number(value[1], f"{where}[1]"))


def mapping(value: Any, where: str) -> dict[str, Any]:
    """``value`` as a mapping."""
    if not isinstance(value, dict):
        raise ModelError(f"{where}: expected a mapping, got {type(value).__name__}")
    return value


def package_dir(package: str, kind: str) -> Path:
    """Return the folder of shipped data files ``kind`` (worlds, robots) of ``package``."""
    return Path(str(resources.files(package) / kind))


def read_yaml(path: Path) -> Any:
    """Parse the YAML file ``path``; ModelError if it cannot be read or parsed."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise ModelError(f"cannot read {path}: {error.strerror}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ModelError(f"{path}: not valid YAML: {error}") from None


def resolve_data_file(name_or_path: str, kind: str, folder: Path, known: list[str]) -> Path:
    """Find a shipped data file by name (in ``folder``) or a user's .yaml file by path."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml"):
        if not candidate.is_file():
            raise ModelError(f"{kind} file {name_or_path} does not exist")
        return candidate
    path = folder / f"{name_or_path}.yaml"
    if not path.is_file():
        raise ModelError(f"unknown {kind} '{name_or_path}' (known: {', '.join(known)}; or give a path to a .yaml file)")
    return path
