"""Validation helpers for the project's YAML data files (robot models, worlds, experiments).

Every check names where the bad value sits (``file: key[index]``) and raises ``ModelError``. Its
``public`` text names the field and the rule but none of the file's values (what a rejection sent
over the network may say). ``parse_yaml``/``read_yaml`` are the one place YAML files are parsed: a
syntax error is one line with the file, line, column and problem.
"""
from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any

import yaml


class ModelError(ValueError):
    """A robot or world file is missing, malformed or describes something impossible.

    ``public``: the message without any value read from the file (default: the message itself).
    """

    def __init__(self, message: str, public: str | None = None) -> None:
        super().__init__(message)
        self.public = message if public is None else public


def require(data: dict[str, Any], key: str, where: str) -> Any:
    """Return the value of ``key`` in ``data``; ModelError naming ``where`` if it is missing."""
    if key not in data:
        raise ModelError(f"{where}: missing key '{key}'")
    return data[key]


def number(value: Any, where: str, low: float = -math.inf, high: float = math.inf) -> float:
    """``value`` as a finite float in [low, high]; ModelError naming ``where`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelError(f"{where}: expected a number, got {value!r}", f"{where}: expected a number")
    number = float(value)
    if not math.isfinite(number):
        raise ModelError(f"{where}: must be finite, got {number}", f"{where}: must be finite")
    if not low <= number <= high:
        raise ModelError(f"{where}: {number} is outside [{low}, {high}]", f"{where}: outside [{low}, {high}]")
    return number


def flag(value: Any, where: str) -> bool:
    """``value`` as a bool (YAML true/false only)."""
    if not isinstance(value, bool):
        raise ModelError(f"{where}: expected true or false, got {value!r}", f"{where}: expected true or false")
    return value


def point(value: Any, where: str) -> tuple[float, float]:
    """``value`` as a finite point (x, y)."""
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ModelError(f"{where}: expected a point [x, y], got {value!r}", f"{where}: expected a point [x, y]")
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
    """Parse the YAML file ``path``; ModelError (one line) if it cannot be read, decoded or parsed."""
    try:
        data = path.read_bytes()
    except OSError as error:
        raise ModelError(f"cannot read {path}: {error.strerror}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data[:error.start].count(b"\n") + 1
        raise ModelError(f"{path}: line {line}: not UTF-8 text") from None
    return parse_yaml(text, str(path))


def parse_yaml(text: str, source: str) -> Any:
    """Parse YAML ``text`` read from ``source``; a syntax error is ModelError as one line.

    ``source: line L, column C: not valid YAML: <problem>`` (public text: without the problem,
    which may quote the file).
    """
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        at, what = _yaml_problem(error, text)
        raise ModelError(f"{source}: {at}not valid YAML: {what}", f"{source}: {at}not valid YAML") from None


def _yaml_problem(error: yaml.YAMLError, text: str) -> tuple[str, str]:
    """Return ("line L, column C: " or "", the problem in one line) of a YAML error."""
    mark = getattr(error, "problem_mark", None) or getattr(error, "context_mark", None)
    what = getattr(error, "problem", None) or getattr(error, "context", None) or str(error)
    if mark is not None:
        line, column = mark.line + 1, mark.column + 1
    elif isinstance(error, yaml.reader.ReaderError):  # a character YAML does not allow; position: its offset
        before = text[:error.position]
        line, column = before.count("\n") + 1, len(before) - (before.rfind("\n") + 1) + 1
        what = f"{error.reason} (character #x{error.character:04x})" if isinstance(error.character, int) else what
    else:
        line = column = 0
    what = " ".join(str(what).split()) or type(error).__name__
    return (f"line {line}, column {column}: " if line else ""), what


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
