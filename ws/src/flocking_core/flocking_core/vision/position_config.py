"""The thresholds of the position-marker detector (vision/detect_position.py), one plain field each.

The tracker exposes every field as a ROS parameter and settings key ``detector.<field>``
(``dataclasses.fields``; each field's ``metadata["description"]`` says what it is, ``metadata["range"]``
its (low, high)). Tuning: see
docs/TRACKER.md, "Markers in a lab's light".
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

_DESCRIPTIONS = {
    "window_px": "local background window (px, odd; several marker diameters)",
    "contrast_ratio": "a candidate pixel is this many times brighter than the local background",
    "min_contrast": "... and at least this many grey levels brighter",
    "edge_level": "marker edge: this fraction of the way from its surround to its plateau",
    "ring_level": "heading ring: darker than this fraction of the way from the surround to the plateau",
    "min_ring_contrast": "no heading from a marker less than this many grey levels above its surround",
    "min_body_px": "without a calibration: smallest marker area (px^2)",
    "max_body_px": "without a calibration: largest marker area (px^2)",
    "min_dot_px": "smallest dark ring (heading) area (px^2)",
    "area_tolerance": "marker's area on the plane within this fraction of the disc's",
    "radius_tolerance": "every outline point within this fraction of the disc's radius from its centre",
    "dot_tolerance": "heading dot within this fraction of dot_offset from where it belongs",
}
_LIMITS = {"window_px": (3, 2001), "contrast_ratio": (1.0, 100.0), "min_contrast": (1.0, 255.0),
           "edge_level": (0.05, 0.95), "ring_level": (0.05, 0.95), "min_ring_contrast": (0.0, 255.0),
           "min_body_px": (1.0, 1e7), "max_body_px": (1.0, 1e8),
           "min_dot_px": (0.5, 1e6), "area_tolerance": (0.01, 1.0), "radius_tolerance": (0.01, 1.0),
           "dot_tolerance": (0.01, 1.0)}


def _meta(name: str) -> dict[str, object]:
    """Return a field's metadata: its description and its range (low, high)."""
    return {"description": _DESCRIPTIONS[name], "range": _LIMITS[name]}


@dataclass(frozen=True)
class PositionConfig:
    """Thresholds of the ``position`` detector (module doc); pixels, grey levels and fractions."""

    window_px: int = field(default=101, metadata=_meta("window_px"))
    contrast_ratio: float = field(default=1.8, metadata=_meta("contrast_ratio"))
    min_contrast: float = field(default=12.0, metadata=_meta("min_contrast"))
    edge_level: float = field(default=0.5, metadata=_meta("edge_level"))
    ring_level: float = field(default=0.7, metadata=_meta("ring_level"))
    min_ring_contrast: float = field(default=0.0, metadata=_meta("min_ring_contrast"))
    min_body_px: float = field(default=150.0, metadata=_meta("min_body_px"))
    max_body_px: float = field(default=20000.0, metadata=_meta("max_body_px"))
    min_dot_px: float = field(default=6.0, metadata=_meta("min_dot_px"))
    area_tolerance: float = field(default=0.3, metadata=_meta("area_tolerance"))
    radius_tolerance: float = field(default=0.13, metadata=_meta("radius_tolerance"))
    dot_tolerance: float = field(default=0.35, metadata=_meta("dot_tolerance"))

    def __post_init__(self) -> None:
        """Refuse impossible thresholds with a ValueError naming the field."""
        for item in dataclasses.fields(self):
            value, (low, high) = getattr(self, item.name), _LIMITS[item.name]
            kind = int if item.type in ("int", int) else float
            if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind is int and
                                                                                 not isinstance(value, int)):
                raise ValueError(f"PositionConfig.{item.name} must be {'an integer' if kind is int else 'a number'}, "
                                 f"got {value!r}")
            if not (math.isfinite(value) and low <= value <= high):
                raise ValueError(f"PositionConfig.{item.name} must be in [{low}, {high}], got {value!r}")
        if self.window_px % 2 == 0:
            raise ValueError(f"PositionConfig.window_px must be odd and >= 3, got {self.window_px}")
        if not self.min_dot_px < self.min_body_px < self.max_body_px:
            raise ValueError("PositionConfig.min_dot_px < min_body_px < max_body_px is needed, got "
                             f"{self.min_dot_px}, {self.min_body_px}, {self.max_body_px}")
