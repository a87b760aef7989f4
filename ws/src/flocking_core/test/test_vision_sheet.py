"""Marker sheets: printed at true scale (sizes measured back in the PNG), decodable, paged, with the DPI stored."""
import re
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from flocking_core.vision.markers import MarkerGeometry
from flocking_core.vision.sheet import PAPERS, describe, layout, marker_items, target_items, write_sheet

GEOMETRY = MarkerGeometry()


def png_dpi(path: Path) -> float:
    """Return the horizontal resolution (dots per inch) of a PNG's pHYs chunk; fail if it has none."""
    data = path.read_bytes()
    at = data.index(b"pHYs")
    x, y, unit = struct.unpack(">IIB", data[at + 4:at + 13])
    assert unit == 1 and x == y and zlib.crc32(data[at:at + 13]) == struct.unpack(">I", data[at + 13:at + 17])[0]
    return x * 0.0254


def pdf_pages(path: Path) -> list[tuple[float, float]]:
    """Return each page's MediaBox size (points) of a PDF written by matplotlib."""
    text = path.read_bytes().decode("latin-1")
    boxes = re.findall(r"/MediaBox\s*\[\s*0\s+0\s+([\d.]+)\s+([\d.]+)\s*\]", text)
    assert len(re.findall(r"/Type\s*/Page\b", text)) == len(boxes)
    return [(float(w), float(h)) for w, h in boxes]


def read_grey(path: Path) -> np.ndarray:
    """Return the grey image at ``path`` (it must be readable)."""
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    assert image is not None
    return image


def circle_fit(points: np.ndarray) -> tuple[float, float, float]:
    """Return the least-squares circle (cx, cy, r) through points (N, 2)."""
    x, y = points[:, 0], points[:, 1]
    a = np.column_stack([x, y, np.ones(len(x))])
    c = np.linalg.lstsq(a, x * x + y * y, rcond=None)[0]
    cx, cy = c[0] / 2.0, c[1] / 2.0
    return cx, cy, float(np.sqrt(c[2] + cx * cx + cy * cy))


def test_position_marker_sizes_measured_back_at_the_dpi(tmp_path):
    dpi = 150.0
    (path,) = write_sheet(tmp_path / "disc.png", marker_items("position", 1, GEOMETRY), GEOMETRY, "a4", dpi)
    assert png_dpi(path) == pytest.approx(dpi, abs=0.02)  # pHYs stores whole pixels per metre
    grey = read_grey(path)
    px_per_m = dpi / 0.0254
    assert grey.shape == (int(297 / 25.4 * dpi), int(210 / 25.4 * dpi))  # A4 in whole pixels
    count, labels, stats, centroids = cv2.connectedComponentsWithStats((grey < 128).astype(np.uint8))
    ring = int(np.argmax(stats[1:, cv2.CC_STAT_AREA])) + 1  # the largest black blob
    outer = 2.0 * (GEOMETRY.dot_radius + GEOMETRY.dot_gap) * px_per_m
    assert abs(stats[ring, cv2.CC_STAT_WIDTH] - outer) <= 1.0 and abs(stats[ring, cv2.CC_STAT_HEIGHT] - outer) <= 1.0
    x0, y0, w, h = stats[ring, :4]
    hole = grey[y0:y0 + h, x0:x0 + w] >= 128
    rows = np.flatnonzero(hole[:, w // 2] & (np.arange(h) > 2) & (np.arange(h) < h - 3))
    assert abs(len(rows) - 2.0 * GEOMETRY.dot_radius * px_per_m) <= 1.0  # the white dot's diameter
    ring_cx, ring_cy = centroids[ring]
    guess = np.array([ring_cy + GEOMETRY.dot_offset * px_per_m, ring_cx])  # about where the disc's centre is
    grey_px = np.argwhere((grey > 60) & (grey < 200)).astype(float)
    near = np.abs(np.hypot(*(grey_px - guess).T) - GEOMETRY.disc_radius * px_per_m) < 15.0
    cy, cx, radius = circle_fit(grey_px[near])  # the dashed grey cut circle
    assert abs(2.0 * radius - 2.0 * GEOMETRY.disc_radius * px_per_m) <= 1.0
    assert near.sum() > 1000 and abs(ring_cx - cx) <= 1.0
    assert abs((cy - ring_cy) - GEOMETRY.dot_offset * px_per_m) <= 1.0  # the dot is ahead: up the page


def test_aruco_tags_decode_with_their_ids_and_size(tmp_path):
    dpi = 100.0
    paths = write_sheet(tmp_path / "tags.png", marker_items("aruco", 3, GEOMETRY), GEOMETRY, "a3", dpi)
    assert [p.name for p in paths] == ["tags-1.png", "tags-2.png", "tags-3.png"]
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    for k, path in enumerate(paths):
        corners, ids, _ = detector.detectMarkers(read_grey(path))
        assert ids is not None and ids.ravel().tolist() == [k]
        quad = corners[0].reshape(4, 2)
        assert quad[0, 1] < quad[3, 1] and quad[1, 1] < quad[2, 1]  # the tag's top edge is at the page's top
        grey = read_grey(path)
        stats = cv2.connectedComponentsWithStats((grey < 128).astype(np.uint8))[2]
        tag = int(np.argmax(stats[1:, cv2.CC_STAT_AREA])) + 1  # the black border holds the tag together
        side = GEOMETRY.aruco_side * dpi / 0.0254
        assert abs(stats[tag, cv2.CC_STAT_WIDTH] - side) <= 1.0 and abs(stats[tag, cv2.CC_STAT_HEIGHT] - side) <= 1.0
        assert png_dpi(path) == pytest.approx(dpi, abs=0.02)  # pHYs stores whole pixels per metre


@pytest.mark.parametrize("paper, points", [("a4", (595.276, 841.89)), ("letter", (612.0, 792.0)),
                                           ("a3", (841.89, 1190.551))])
def test_pdf_pages_have_the_paper_size(tmp_path, paper, points):
    items = marker_items("position", 3, GEOMETRY)
    (path,) = write_sheet(tmp_path / "discs.pdf", items, GEOMETRY, paper)
    cols, rows = layout(items[0].size_mm, paper)
    pages = pdf_pages(path)
    assert len(pages) == -(-3 // (cols * rows))
    assert all(w == pytest.approx(points[0], abs=0.01) and h == pytest.approx(points[1], abs=0.01) for w, h in pages)


def test_layout_and_refusals():
    assert layout(200.0, "a4") == (1, 1) and layout(80.0, "a4") == (2, 2) and layout(200.0, "a3") == (1, 1)
    with pytest.raises(ValueError, match=r"213.3 mm wide does not fit on A4 .*: use --paper a3"):
        layout(1000.0 * GEOMETRY.aruco_quiet_side, "a4")
    with pytest.raises(ValueError, match="does not fit on A3"):
        layout(300.0, "a3")
    with pytest.raises(ValueError, match="DICT_4X4_50 has ids 0..49"):
        marker_items("aruco", 51, GEOMETRY)
    with pytest.raises(ValueError, match="--mode 'ring'"):
        marker_items("ring", 2, GEOMETRY)
    items = marker_items("position", 1, GEOMETRY)
    for path, paper, dpi, message in (("x.jpg", "a4", 300.0, "a .pdf or .png"), ("x.pdf", "a5", 300.0, "--paper 'a5'"),
                                      ("x.png", "a4", 10.0, "--dpi 10")):
        with pytest.raises(ValueError, match=message):
            write_sheet(path, items, GEOMETRY, paper, dpi)
    assert set(PAPERS) == {"a4", "letter", "a3"}
    assert "disc 200 mm diameter" in describe("position", GEOMETRY)[0]
    assert "160 mm wide" in describe("aruco", GEOMETRY)[0] and "213.3 mm" in describe("aruco", GEOMETRY)[1]


def test_target_grid():
    items, target = target_items((3, 2), 6.0, 0.15, 0.5)
    assert [(m.marker_id, m.x, m.y) for m in target.markers] == [
        (0, 0.5, 0.5), (1, 3.0, 0.5), (2, 5.5, 0.5), (3, 0.5, 5.5), (4, 3.0, 5.5), (5, 5.5, 5.5)]
    assert items[0].size_mm == pytest.approx(200.0) and "x 0.500 m, y 0.500 m" in items[0].label
    for grid, arena, size, message in (((1, 3), 6.0, 0.15, "--grid 1x3"), ((8, 8), 6.0, 0.15, "at most 50"),
                                       ((3, 3), 6.0, 5.0, "--size 5"), ((3, 3), 0.8, 0.15, "--inset")):
        with pytest.raises(ValueError, match=message):
            target_items(grid, arena, size, 0.5)
