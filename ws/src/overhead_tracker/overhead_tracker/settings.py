"""The tracker's settings file: every tracker parameter in one YAML file, checked before the node starts.

The file is a ROS 2 parameters file (``overhead_tracker: {ros__parameters: {...}}``, or ``/**``) or the
bare mapping of parameters. Nested mappings are the dotted names: ``detector: {offset: 40}`` is the
parameter ``detector.offset``. ``load_settings`` refuses an unknown name (with the closest known
ones), a value of the wrong type or outside the parameter's range, naming the file and the key; the
checks come from the node's own declarations (``parameters.declare_parameters``), so the file and the
node can never disagree. ``settings_yaml`` writes every parameter with its default and description:
``flock tracker params`` prints it as a starting point.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rcl_interfaces.msg import ParameterDescriptor

from flocking_core.checks import ModelError, read_yaml

from .parameters import declare_parameters

NODE_NAME = "overhead_tracker"


@dataclass(frozen=True)
class Declared:
    """One declared parameter: its default and descriptor."""

    default: Any
    descriptor: ParameterDescriptor


class ParameterTable:
    """Records ``declare_parameter`` calls instead of declaring them: the tracker's parameters as data."""

    def __init__(self) -> None:
        self.declared: dict[str, Declared] = {}
        declare_parameters(self)

    def declare_parameter(self, name: str, value: Any, descriptor: ParameterDescriptor) -> Any:
        """Record parameter ``name``."""
        self.declared[name] = Declared(value, descriptor)
        return value


def _flatten(values: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _parameters_of(data: Any, where: str) -> dict[str, Any]:
    """Return the parameters of a ROS parameters file (this node's or ``/**``) or of a bare mapping."""
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ModelError(f"{where}: expected a mapping of tracker parameters, got {type(data).__name__}")
    nodes = {key: value for key, value in data.items()
             if isinstance(value, dict) and "ros__parameters" in value}
    if not nodes:
        return _flatten(data)
    params: dict[str, Any] = {}
    for key in ("/**", NODE_NAME, f"/{NODE_NAME}"):
        section = nodes.pop(key, None)
        if section is not None:
            params.update(_flatten(section["ros__parameters"] or {}))
    if nodes:
        raise ModelError(f"{where}: parameters for other nodes ({', '.join(map(str, nodes))}): this file is the "
                         f"tracker's ('{NODE_NAME}' or '/**')")
    return params


def check_value(name: str, value: Any, declared: Declared, where: str) -> Any:
    """Return ``value`` if it fits parameter ``name``'s type and range, else ModelError naming both."""
    default, descriptor = declared.default, declared.descriptor
    if isinstance(default, bool) or isinstance(value, bool):
        if not isinstance(value, bool) or not isinstance(default, bool):
            raise ModelError(f"{where}: {name}: expected {type(default).__name__}, got {value!r}")
    elif isinstance(default, float) and isinstance(value, int):
        value = float(value)
    if isinstance(default, list):
        if not isinstance(value, list):
            raise ModelError(f"{where}: {name}: expected a list, got {value!r}")
        return value
    if type(value) is not type(default):
        raise ModelError(f"{where}: {name}: expected {type(default).__name__}, got {value!r}")
    for span in list(descriptor.floating_point_range) + list(descriptor.integer_range):
        if not (isinstance(value, (int, float)) and math.isfinite(value)
                and span.from_value <= value <= span.to_value):
            raise ModelError(f"{where}: {name}: {value!r} is outside [{span.from_value}, {span.to_value}]")
    return value


def load_settings(path: str | Path) -> dict[str, Any]:
    """Return the tracker parameters of the settings file ``path``, checked (module doc); ModelError otherwise."""
    where = str(path)
    params = _parameters_of(read_yaml(Path(path)), where)
    table = ParameterTable().declared
    checked: dict[str, Any] = {}
    for name, value in params.items():
        if name not in table:
            near = difflib.get_close_matches(name, table, n=3)
            hint = f" (did you mean {', '.join(near)}?)" if near else ""
            raise ModelError(f"{where}: {name}: not a tracker parameter{hint}; `flock tracker params` lists them")
        checked[name] = check_value(name, value, table[name], where)
    return checked


def settings_yaml() -> str:
    """Return a ROS parameters file with every tracker parameter at its default, each with its description."""
    lines = [f"# Every parameter of the {NODE_NAME} node, at its default (`flock tracker params`).",
             "# Use it with `flock lab --tracker-config FILE` or `--ros-args --params-file FILE`.",
             f"{NODE_NAME}:", "  ros__parameters:"]
    groups: dict[str, list[tuple[str, Declared]]] = {}
    for name, declared in ParameterTable().declared.items():
        group, _, leaf = name.rpartition(".")
        groups.setdefault(group, []).append((leaf, declared))
    for group, items in groups.items():
        indent = "    " if not group else "      "
        if group:
            lines.append(f"    {group}:")
        for leaf, declared in items:
            span = list(declared.descriptor.floating_point_range) + list(declared.descriptor.integer_range)
            limits = f" [{span[0].from_value:g}, {span[0].to_value:g}]" if span else ""
            lines.append(f"{indent}# {declared.descriptor.description}{limits}")
            value = yaml.safe_dump(declared.default, default_flow_style=True).strip().removesuffix("...").strip()
            lines.append(f"{indent}{leaf}: {value}")
    return "\n".join(lines) + "\n"
