"""Printable sheets of the robots' top markers at true scale (PDF pages or PNG at a stated DPI).

Sizes come from ``MarkerGeometry`` (``vision/markers.py``), the markers the renderer draws and the
detector assumes. Page coordinates are millimetres from the paper's top-left corner, y down; the
robot's front is the page's up. Each page has a header (what is on it, the sizes, "print at 100 %")
and a 100 mm check ruler; nothing is drawn within ``MARGIN_MM`` of the paper's edge.

* ``position``: per robot a disc of ``disc_radius`` (cut along the dashed circle: the white paper is
  the bright disc), the black ring and the white heading dot ``dot_offset`` ahead of the centre.
  Every robot's marker is the same; the robot numbers above them are only cut-out guides.
* ``aruco``: robot k's tag, ArUco id k of ``aruco_dictionary``, ``aruco_side`` wide (black border
  included), on its white square ``aruco_quiet_side`` wide (cut along the dashed square); the tag's
  top edge (arrow) faces the robot's front.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from flocking_core.vision.calibrate import CalibrationTarget, TargetMarker
from flocking_core.vision.markers import MarkerGeometry

__all__ = ["PAPERS", "MARGIN_MM", "SheetItem", "marker_items", "target_items", "describe", "layout", "draw_page",
           "write_sheet"]

PAPERS = {"a4": (210.0, 297.0), "letter": (215.9, 279.4), "a3": (297.0, 420.0)}  # portrait, mm
MARGIN_MM = 5.0    # printers leave about this much of each edge blank
HEADER_MM = 24.0   # the text lines at the top
FOOTER_MM = 14.0   # the check ruler at the bottom
LABEL_MM = 8.0     # the label above each marker
GAP_MM = 6.0       # between markers
CUT: dict[str, Any] = {"color": "0.45", "linewidth": 0.6, "linestyle": (0, (6, 4)), "fill": False}  # dashed cut line
MM_PER_INCH = 25.4


@dataclass(frozen=True)
class SheetItem:
    """One marker of a sheet: what it is ("disc", "tag"), its number (robot or id), its cut size (mm), label."""

    kind: str
    number: int
    size_mm: float
    label: str
    dictionary: str = "DICT_4X4_50"
    tag_mm: float = 0.0
    note: str = ""


def _mm(metres: float) -> str:
    """Return a length in metres as millimetres text: 200, 44, 213.3."""
    return f"{1000.0 * metres:.1f}".removesuffix(".0")


def describe(mode: str, geometry: MarkerGeometry) -> list[str]:
    """Return the sizes of ``mode``'s marker as text lines (for the sheet and stdout)."""
    g = geometry
    if mode == "position":
        return [f"position marker: disc {_mm(2 * g.disc_radius)} mm diameter (cut along the dashed circle), white on "
                "the robot's dark top",
                f"heading dot {_mm(2 * g.dot_radius)} mm diameter, its centre {_mm(g.dot_offset)} mm ahead of the "
                f"disc's centre, in a black ring {_mm(g.dot_gap)} mm wide ({_mm(2 * (g.dot_radius + g.dot_gap))} mm "
                "outside diameter)", "the dot marks the robot's front; every robot carries the same marker"]
    return [f"ArUco tag: {g.aruco_dictionary}, {_mm(g.aruco_side)} mm wide (black border included), robot k carries "
            "id k", f"on a white square {_mm(g.aruco_quiet_side)} mm wide (cut along the dashed square); the arrow "
            "and the tag's top edge face the robot's front"]


def marker_items(mode: str, robots: int, geometry: MarkerGeometry) -> list[SheetItem]:
    """Return the markers of ``robots`` robots in ``mode`` (position or aruco); ValueError if out of range."""
    if mode not in ("position", "aruco"):
        raise ValueError(f"--mode {mode!r}: expected position or aruco")
    if mode == "aruco":
        ids = len(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, geometry.aruco_dictionary)).bytesList)
        if not 1 <= robots <= ids:
            raise ValueError(f"--robots {robots}: {geometry.aruco_dictionary} has ids 0..{ids - 1}, so 1..{ids} robots")
        return [SheetItem("tag", k, 1000.0 * geometry.aruco_quiet_side, f"robot {k}: id {k}   front \u2191",
                          geometry.aruco_dictionary, 1000.0 * geometry.aruco_side) for k in range(robots)]
    if not 1 <= robots <= 1000:
        raise ValueError(f"--robots {robots}: expected 1..1000")
    return [SheetItem("disc", k, 2000.0 * geometry.disc_radius, f"robot {k}   front \u2191 (cut-out guide)")
            for k in range(robots)]


def target_items(grid: tuple[int, int], arena: float, size: float, inset: float,
                 dictionary: str = "DICT_4X4_50") -> tuple[list[SheetItem], CalibrationTarget]:
    """Return the sheet items and the target of a calibration target: a cols x rows grid of ArUco tags.

    Tag k (ids 0.. row by row from world (inset, inset)) lies flat with its centre on the grid over
    [inset, arena - inset]^2 (m) and its top edge towards world +y; ``size`` m is its side.
    """
    cols, rows = grid
    tags = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    ids, quiet = len(tags.bytesList), 1.0 + 2.0 / (tags.markerSize + 2)  # one cell of white each side
    if not (2 <= cols <= 20 and 2 <= rows <= 20 and cols * rows <= ids):
        raise ValueError(f"--grid {cols}x{rows}: expected 2..20 each way and at most {ids} tags ({dictionary})")
    if not (math.isfinite(arena) and 0.5 <= arena <= 100.0 and 0.0 <= inset < arena / 2.0):
        raise ValueError(f"--arena {arena:g} / --inset {inset:g}: expected an arena of 0.5..100 m and an inset "
                         "below half of it")
    if not (math.isfinite(size) and 0.02 <= size <= 1.0):
        raise ValueError(f"--size {size:g}: expected a tag side of 0.02..1 m")
    xs, ys = np.linspace(inset, arena - inset, cols), np.linspace(inset, arena - inset, rows)
    markers = tuple(TargetMarker(j * cols + i, float(x), float(y), size) for j, y in enumerate(ys)
                    for i, x in enumerate(xs))
    items = [SheetItem("tag", m.marker_id, 1000.0 * size * quiet,
                       f"id {m.marker_id}: centre at x {m.x:.3f} m, y {m.y:.3f} m; top edge (\u2191) towards world +y",
                       dictionary, 1000.0 * size) for m in markers]
    return items, CalibrationTarget(markers, dictionary)


def layout(size_mm: float, paper: str) -> tuple[int, int]:
    """Return how many markers ``size_mm`` wide fit a page of ``paper`` (columns, rows); ValueError if none."""
    width, height = PAPERS[paper]
    usable_w, usable_h = width - 2 * MARGIN_MM, height - 2 * MARGIN_MM - HEADER_MM - FOOTER_MM
    cols = int((usable_w + GAP_MM + 1e-9) // (size_mm + GAP_MM))
    rows = int((usable_h + GAP_MM + 1e-9) // (LABEL_MM + size_mm + GAP_MM))
    if cols < 1 or rows < 1:
        bigger = [name for name, (w, h) in PAPERS.items() if w * h > width * height]
        hint = f": use --paper {bigger[0]}" if bigger else ""
        raise ValueError(f"a marker {size_mm:.1f} mm wide does not fit on {paper.upper()} ({width:g} x {height:g} mm, "
                         f"{MARGIN_MM:g} mm margins, header and ruler){hint}")
    return cols, rows


def _ruler(ax: Axes, x: float, y: float) -> None:
    """Draw the 100 mm check ruler with its left end at (x, y) mm."""
    ax.plot([x, x + 100.0], [y, y], color="black", linewidth=0.6)
    for mm in range(101):
        tick = 4.0 if mm % 10 == 0 else 2.5 if mm % 5 == 0 else 1.5
        ax.plot([x + mm, x + mm], [y, y - tick], color="black", linewidth=0.3)
        if mm % 10 == 0:
            ax.text(x + mm, y + 1.0, str(mm // 10), fontsize=6, ha="center", va="top")
    ax.text(x + 104.0, y, "cm: this ruler must measure 100 mm", fontsize=7, va="center")


def _tag(ax: Axes, item: SheetItem, cx: float, cy: float) -> None:
    """Draw an ArUco tag (top = robot's front) with its dashed white square, centred on (cx, cy) mm."""
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, item.dictionary))
    cells = dictionary.markerSize + 2
    bits = cv2.aruco.generateImageMarker(dictionary, item.number, cells, borderBits=1)
    cell = item.tag_mm / cells
    x0, y0 = cx - item.tag_mm / 2.0, cy - item.tag_mm / 2.0
    for r, c in zip(*np.nonzero(bits < 128)):
        ax.add_patch(Rectangle((x0 + c * cell, y0 + r * cell), cell, cell, facecolor="black", edgecolor="none",
                               linewidth=0, antialiased=False))
    half = item.size_mm / 2.0
    ax.add_patch(Rectangle((cx - half, cy - half), item.size_mm, item.size_mm, **CUT))


def _disc(ax: Axes, geometry: MarkerGeometry, cx: float, cy: float) -> None:
    """Draw a position marker (dashed disc outline, black ring, white dot ahead) centred on (cx, cy) mm."""
    g = geometry
    ax.add_patch(Circle((cx, cy), 1000.0 * g.disc_radius, **CUT))
    dot = (cx, cy - 1000.0 * g.dot_offset)  # ahead = up the page
    ax.add_patch(Circle(dot, 1000.0 * (g.dot_radius + g.dot_gap), facecolor="black", edgecolor="none", linewidth=0))
    ax.add_patch(Circle(dot, 1000.0 * g.dot_radius, facecolor="white", edgecolor="none", linewidth=0))


def draw_page(items: list[SheetItem], geometry: MarkerGeometry, paper: str, header: list[str],
              dpi: float | None = None) -> Figure:
    """Return one page (a matplotlib Figure at the paper's true size) with ``items`` laid out under ``header``.

    With ``dpi`` (a raster page) the page is cut to whole pixels (under a pixel less than the paper), so
    that one millimetre is exactly ``dpi / 25.4`` pixels.
    """
    width, height = PAPERS[paper]
    if dpi is not None:
        width, height = (math.floor(side / MM_PER_INCH * dpi) / dpi * MM_PER_INCH for side in (width, height))
    fig = Figure(figsize=(width / MM_PER_INCH, height / MM_PER_INCH))
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_xlim(0.0, width)
    ax.set_ylim(height, 0.0)
    ax.set_axis_off()
    for k, line in enumerate(header):
        ax.text(MARGIN_MM + 2.0, MARGIN_MM + 2.0 + 3.8 * k, line, fontsize=7 if k else 9, va="top",
                fontweight="normal" if k else "bold")
    size = items[0].size_mm
    cols, _ = layout(size, paper)
    used = min(cols, len(items))
    left = (width - used * size - (used - 1) * GAP_MM) / 2.0
    for k, item in enumerate(items):
        r, c = divmod(k, cols)
        top = MARGIN_MM + HEADER_MM + r * (LABEL_MM + size + GAP_MM)
        cx, cy = left + c * (size + GAP_MM) + size / 2.0, top + LABEL_MM + size / 2.0
        ax.text(cx, top + LABEL_MM - 2.0, item.label, fontsize=8, ha="center", va="bottom")
        (_tag(ax, item, cx, cy) if item.kind == "tag" else _disc(ax, geometry, cx, cy))
    _ruler(ax, MARGIN_MM + 2.0, height - MARGIN_MM - 6.0)
    return fig


def pages_of(items: list[SheetItem], paper: str) -> list[list[SheetItem]]:
    """Split ``items`` into pages of ``paper``."""
    cols, rows = layout(items[0].size_mm, paper)
    per_page = cols * rows
    return [items[k:k + per_page] for k in range(0, len(items), per_page)]


def write_sheet(path: str | Path, items: list[SheetItem], geometry: MarkerGeometry, paper: str = "a4",
                dpi: float = 300.0, title: str = "markers", lines: list[str] | None = None) -> list[Path]:
    """Write ``items`` as a PDF (all pages in one file) or PNG (one file per page: name-1.png, ...); return paths.

    ``lines`` describe the markers (``describe``); each page's header adds ``title``, the page number,
    the paper and "print at 100 %". ValueError for an unknown paper, extension or DPI.
    """
    path = Path(path)
    if paper not in PAPERS:
        raise ValueError(f"--paper {paper!r}: expected one of {', '.join(PAPERS)}")
    if path.suffix.lower() not in (".pdf", ".png"):
        raise ValueError(f"--out {path}: expected a .pdf or .png file name")
    if not (math.isfinite(dpi) and 50.0 <= dpi <= 1200.0):
        raise ValueError(f"--dpi {dpi:g}: expected 50..1200")
    pages = pages_of(items, paper)
    width, height = PAPERS[paper]
    scale = f"{paper.upper()} {width:g} x {height:g} mm" + ("" if path.suffix.lower() == ".pdf" else f", {dpi:g} DPI")
    headers = [[f"{title}, page {p + 1} of {len(pages)}: PRINT AT 100 %", *(lines or []),
                f"{scale}: print at 100 % (actual size, no scaling, no fit to page); the ruler below must measure "
                "100 mm"] for p in range(len(pages))]
    if path.suffix.lower() == ".pdf":
        with PdfPages(path, metadata={"Title": "flock markers", "Subject": "print at 100 %"}) as pdf:
            for page, header in zip(pages, headers):
                pdf.savefig(draw_page(page, geometry, paper, header))
        return [path]
    out = [path] if len(pages) == 1 else \
        [path.with_name(f"{path.stem}-{p + 1}{path.suffix}") for p in range(len(pages))]
    for page, header, target in zip(pages, headers, out):
        draw_page(page, geometry, paper, header, dpi).savefig(target, dpi=dpi, metadata={"Description": header[-1]})
    return out
