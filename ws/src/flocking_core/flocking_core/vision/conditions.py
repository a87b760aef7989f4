"""A lab's viewing conditions as data: named camera set-ups and render effects, read from YAML and checked.

A conditions file (``conditions/lab_conditions.yaml`` ships with the package) is a mapping
``conditions: {name: {camera: {...}, render: {...}, occlusion: {...}}}``, every part optional:

* ``camera``: ``mount_height`` (m), ``tilt_deg``, ``k1``, ``k2`` (plumb-bob), ``focal_scale`` (the focal
  length relative to ``CameraModel.default``'s, which fits the arena's side into the image height);
* ``render``: any plain field of ``RenderConfig`` (light, tiles, blur, noise, JPEG; see vision/render.py)
  except ``marker_mode``, ``geometry``, ``fps`` and ``seed``, which the caller gives;
* ``occlusion``: ``rect`` [x_min, y_min, x_max, y_max] m, ``start_s``, ``end_s``, ``height`` (m),
  ``level`` (grey), ``velocity`` [vx, vy] m/s: an arm sweeping across the robots.

A malformed file is refused with one line naming the file and the key (``ModelError``).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flocking_core.checks import ModelError, flag, mapping, number, package_dir, read_yaml
from flocking_core.vision.camera import CameraModel
from flocking_core.vision.markers import MarkerGeometry
from flocking_core.vision.render import Occlusion, RenderConfig

CAMERA_KEYS = {"mount_height": (1.0, 20.0), "tilt_deg": (0.0, 45.0), "k1": (-1.0, 1.0), "k2": (-1.0, 1.0),
               "focal_scale": (0.2, 5.0)}
OCCLUSION_KEYS = ("rect", "start_s", "end_s", "height", "level", "velocity")
CALLER_FIELDS = ("marker_mode", "geometry", "fps", "seed", "occlusion")


@dataclass(frozen=True)
class CameraSetup:
    """Where the camera hangs and its lens: height (m), tilt (deg), k1, k2, focal length scale."""

    mount_height: float = 4.5
    tilt_deg: float = 3.0
    k1: float = -0.1
    k2: float = 0.0
    focal_scale: float = 1.0

    def camera(self, world_side: float, width: int = 1920, height: int = 1080) -> CameraModel:
        """Return the camera above the centre of an arena ``world_side`` m wide, ``width`` x ``height`` px."""
        base = CameraModel.default(world_side, width, height, self.tilt_deg, self.mount_height, k1=self.k1)
        K = np.array(base.K, dtype=np.float64)
        K[0, 0] *= self.focal_scale
        K[1, 1] *= self.focal_scale
        dist = np.array(base.dist, dtype=np.float64)
        dist[1] = self.k2
        return dataclasses.replace(base, K=K, dist=dist)


@dataclass(frozen=True)
class Condition:
    """One named viewing condition: the camera, RenderConfig overrides and an optional occluder."""

    name: str
    camera: CameraSetup = field(default_factory=CameraSetup)
    render: dict[str, Any] = field(default_factory=dict)
    occlusion: Occlusion | None = None

    def render_config(self, marker_mode: str, fps: float = 30.0, seed: int = 0,
                      geometry: MarkerGeometry | None = None) -> RenderConfig:
        """Return the RenderConfig of this condition for ``marker_mode`` at ``fps`` with ``seed``."""
        return RenderConfig(marker_mode=marker_mode, geometry=geometry or MarkerGeometry(), fps=fps, seed=seed,
                            occlusion=self.occlusion, **self.render)


def default_conditions_path() -> Path:
    """Return the shipped conditions file (flocking_core/vision/conditions/lab_conditions.yaml)."""
    return package_dir("flocking_core", "vision/conditions") / "lab_conditions.yaml"


def _render_fields() -> dict[str, Any]:
    """Return the RenderConfig fields a conditions file may set, with their defaults."""
    defaults = RenderConfig()
    return {f.name: getattr(defaults, f.name) for f in dataclasses.fields(RenderConfig) if f.name not in CALLER_FIELDS}


def _render(data: Any, where: str) -> dict[str, Any]:
    """Read a ``render`` mapping: known RenderConfig fields with values of the default's type."""
    known = _render_fields()
    out: dict[str, Any] = {}
    for key, value in mapping(data, where).items():
        at = f"{where}.{key}"
        if key not in known:
            raise ModelError(f"{at}: unknown render setting (known: {', '.join(sorted(known))})")
        default = known[key]
        if isinstance(default, bool):
            out[key] = flag(value, at)
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ModelError(f"{at}: expected an integer, got {value!r}")
            out[key] = value
        else:
            out[key] = number(value, at)
    return out


def _pair(value: Any, where: str, count: int) -> tuple[float, ...]:
    """Read a list of ``count`` numbers."""
    if not isinstance(value, list) or len(value) != count:
        raise ModelError(f"{where}: expected a list of {count} numbers, got {value!r}")
    return tuple(number(v, f"{where}[{i}]") for i, v in enumerate(value))


def _occlusion(data: Any, where: str) -> Occlusion:
    """Read an ``occlusion`` mapping into an Occlusion."""
    block = mapping(data, where)
    for key in block:
        if key not in OCCLUSION_KEYS:
            raise ModelError(f"{where}.{key}: unknown occlusion setting (known: {', '.join(OCCLUSION_KEYS)})")
    if "rect" not in block:
        raise ModelError(f"{where}: missing key 'rect'")
    x0, y0, x1, y1 = _pair(block["rect"], f"{where}.rect", 4)
    if x1 <= x0 or y1 <= y0:
        raise ModelError(f"{where}.rect: expected x_min < x_max and y_min < y_max, got {block['rect']}")
    vx, vy = _pair(block.get("velocity", [0.0, 0.0]), f"{where}.velocity", 2)
    start = number(block.get("start_s", 0.0), f"{where}.start_s", 0.0)
    end = number(block.get("end_s", 1e9), f"{where}.end_s", start)
    return Occlusion(rect=(x0, y0, x1, y1), start_s=start, end_s=end if end < 1e9 else math.inf,
                     height=number(block.get("height", 0.5), f"{where}.height", 0.0, 10.0),
                     level=int(number(block.get("level", 90), f"{where}.level", 0, 255)), velocity=(vx, vy))


def _condition(name: Any, data: Any, where: str) -> Condition:
    """Read one named condition and check that its RenderConfig can be built."""
    if not isinstance(name, str) or not name.replace("_", "").isalnum():
        raise ModelError(f"{where}: condition names are words (letters, digits, _), got {name!r}")
    at = f"{where}.{name}"
    block = mapping(data if data is not None else {}, at)
    for key in block:
        if key not in ("camera", "render", "occlusion"):
            raise ModelError(f"{at}.{key}: unknown part (known: camera, render, occlusion)")
    camera_block = mapping(block.get("camera", {}), f"{at}.camera")
    for key in camera_block:
        if key not in CAMERA_KEYS:
            raise ModelError(f"{at}.camera.{key}: unknown camera setting (known: {', '.join(CAMERA_KEYS)})")
    camera = CameraSetup(**{key: number(value, f"{at}.camera.{key}", *CAMERA_KEYS[key])
                            for key, value in camera_block.items()})
    render = _render(block.get("render", {}), f"{at}.render")
    occlusion = _occlusion(block["occlusion"], f"{at}.occlusion") if "occlusion" in block else None
    condition = Condition(name, camera, render, occlusion)
    try:
        condition.render_config("position")
    except ModelError as error:
        raise ModelError(f"{at}.render: {error}") from None
    return condition


def conditions_from_dict(data: Any, where: str = "<conditions>") -> dict[str, Condition]:
    """Build the named conditions of a parsed conditions file; ModelError naming ``where`` and the key."""
    top = mapping(data, where)
    for key in top:
        if key != "conditions":
            raise ModelError(f"{where}: {key}: unknown key (expected 'conditions')")
    if "conditions" not in top:
        raise ModelError(f"{where}: missing key 'conditions'")
    named = mapping(top["conditions"], f"{where}: conditions")
    if not named:
        raise ModelError(f"{where}: conditions: no condition given")
    return {str(name): _condition(name, block, f"{where}: conditions") for name, block in named.items()}


def load_conditions(path: str | Path | None = None) -> dict[str, Condition]:
    """Read and check a conditions file (default: the shipped one); ModelError naming the file and key."""
    source = Path(path) if path is not None else default_conditions_path()
    return conditions_from_dict(read_yaml(source), str(source))
