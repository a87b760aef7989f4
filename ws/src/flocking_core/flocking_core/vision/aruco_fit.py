"""ArUco tags read and located from all their pixels: soft decoding of candidate quads and a whole-tag fit.

OpenCV's ArUco stage reads a tag's cells by thresholding them, which fails on small (22 px), dim or
blurred tags, and locates it from its outline's four corners. Here a candidate quad is read by
correlating the image patch it spans with every code of the dictionary in its four rotations, drawn
blurred (``BLURS_CELLS``; ``TagBank.decode``). The tag is then located by fitting the code's whole
picture (black border, cells and ``QUIET_CELLS`` of the white quiet zone around it) to the image with
OpenCV's ECC (correlation: blind to the light's level and the contrast; ``TagBank.fit``): on the
calibrated marker plane when there is one (the image resampled through the lens onto the square the
quad stands for, then an affine fit), otherwise in the image (a homography). Corners: the tag's outer
corners in image px (u, v): its top-left, top-right, bottom-right, bottom-left (its "up" edge first).
"""
from __future__ import annotations

import cv2
import numpy as np

from flocking_core.vision.detect_common import MarkerPlane

QUIET_CELLS = 0.75  # white quiet zone fitted around the black border (cells; MarkerGeometry prints 1 cell)
DECODE_PX = 2  # decoding patch: px per cell (sampled at twice that and averaged)
DECODE_SPAN = 0.5  # the decoding patch reaches this far into the quiet zone (cells)
BLURS_CELLS = (0.2, 0.45)  # the blurs (Gaussian sigma, cells) the codes are drawn with for decoding
FIT_PX = 6  # fitted template: px per cell
FIT_BLUR_CELLS = 0.3  # the fitted template's blur (cells)
FIT_ITERATIONS, FIT_EPS = 20, 1e-2  # ECC: at most this many iterations, stop when the update is below eps
FIT_QUIET = 1.0 - round((1.0 - QUIET_CELLS) * FIT_PX) / FIT_PX  # QUIET_CELLS rounded to whole template px
PLANE_MOTION = cv2.MOTION_AFFINE  # on the plane the tag is a square again: an affine fit (6 dof, not 8)
PLANE_PAD_CELLS = 1.5  # the resampled patch reaches this far beyond the tag's border (cells)


def code_image(cells: np.ndarray, px: int, quiet: float) -> np.ndarray:
    """Return a 6x6-cell tag (1 = white) ringed by ``quiet`` cells of white as float32, ``px`` per cell."""
    ring = int(np.ceil(quiet))
    full = np.ones((6 + 2 * ring, 6 + 2 * ring), np.float32)
    full[ring:ring + 6, ring:ring + 6] = cells
    image = cv2.resize(full, None, fx=px, fy=px, interpolation=cv2.INTER_NEAREST)
    cut = int(round((ring - quiet) * px))
    return image[cut:image.shape[0] - cut, cut:image.shape[1] - cut]


def tag_homography(quad: np.ndarray, px: float, quiet: float) -> np.ndarray:
    """Return the homography from a patch (``px`` per cell, ``quiet`` cells around the tag) to the image."""
    a, b = quiet * px - 0.5, (quiet + 6.0) * px - 0.5  # the tag's outer edges (pixel centres are integers)
    src = np.array([[a, a], [b, a], [b, b], [a, b]], np.float32)
    return cv2.getPerspectiveTransform(src, np.asarray(quad, np.float32))


def clockwise(quad: np.ndarray) -> np.ndarray:
    """Return ``quad`` (4, 2) px with its corners in clockwise order on screen."""
    d1, d2 = quad[1] - quad[0], quad[2] - quad[1]
    return quad if d1[0] * d2[1] - d1[1] * d2[0] > 0 else quad[::-1].copy()


class TagBank:
    """One dictionary's codes: blurred pictures for decoding and templates for the fit."""

    def __init__(self, dictionary: cv2.aruco.Dictionary) -> None:
        """Draw every code of ``dictionary`` (4 rotations, each of ``BLURS_CELLS``) for decoding."""
        count, size = len(dictionary.bytesList), dictionary.markerSize + 2
        if size != 6:
            raise ValueError(f"ArUco fit: only 4x4 codes (6x6 cells with the border), got {size - 2}x{size - 2}")
        self.cells = np.array([cv2.aruco.generateImageMarker(dictionary, k, size, borderBits=1) > 0
                               for k in range(count)], np.float32)
        rows = []
        for sigma in BLURS_CELLS:
            for k in range(count):
                for rotation in range(4):
                    picture = code_image(np.rot90(self.cells[k], -rotation), 2 * DECODE_PX, DECODE_SPAN)
                    picture = cv2.GaussianBlur(picture, (0, 0), sigma * 2 * DECODE_PX)
                    rows.append(_normalised(cv2.resize(picture, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)))
        self.bank = np.array(rows, np.float32)  # (blurs * count * 4, pixels)
        self.count = count
        self._templates: dict[int, np.ndarray] = {}

    def template(self, marker: int) -> np.ndarray:
        """Return code ``marker``'s fit template (float32, ``FIT_PX`` per cell, ``QUIET_CELLS`` of white).

        Marker -1: any code's (the border and quiet zone; the inner cells grey).
        """
        if marker not in self._templates:
            cells = self.cells[marker] if marker >= 0 else np.pad(np.full((4, 4), 0.5, np.float32), 1)
            picture = code_image(cells, FIT_PX, 1.0)
            picture = cv2.GaussianBlur(picture, (0, 0), FIT_BLUR_CELLS * FIT_PX)
            cut = int(round((1.0 - QUIET_CELLS) * FIT_PX))
            self._templates[marker] = np.ascontiguousarray(picture[cut:picture.shape[0] - cut,
                                                                   cut:picture.shape[1] - cut])
        return self._templates[marker]

    def decode(self, gray: np.ndarray, quads: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Read quads (m, 4, 2) px, clockwise: return the best code (m,), its rotation (m,) and scores (m, 2).

        Scores: the best code's correlation with the patch and its lead over the second best (another
        code or rotation). Rotation r: the quad's corner r is the tag's top-left.
        """
        if len(quads) == 0:
            return np.zeros(0, int), np.zeros(0, int), np.zeros((0, 2))
        side = int(round((6 + 2 * DECODE_SPAN) * 2 * DECODE_PX))
        patches = []
        for quad in quads:
            H = tag_homography(quad, 2 * DECODE_PX, DECODE_SPAN)
            patch = cv2.warpPerspective(gray, H, (side, side), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
            patches.append(_normalised(cv2.resize(patch.astype(np.float32), None, fx=0.5, fy=0.5,
                                                  interpolation=cv2.INTER_AREA)))
        scores = (np.array(patches, np.float32) @ self.bank.T).reshape(len(quads), len(BLURS_CELLS), -1).max(axis=1)
        order = np.argsort(scores, axis=1)
        best, second = order[:, -1], order[:, -2]
        rows = np.arange(len(quads))
        lead = scores[rows, best] - scores[rows, second]
        return best // 4, best % 4, np.column_stack([scores[rows, best], lead])

    def fit(self, gray: np.ndarray, quad: np.ndarray, marker: int,
            plane: MarkerPlane | None = None) -> tuple[np.ndarray, float] | None:
        """Fit code ``marker`` (-1: any) to ``gray`` from the corners ``quad`` (its own order); see ``fit_all``."""
        return self.fit_all(gray, [quad], [marker], plane)[0]

    def fit_all(self, gray: np.ndarray, quads: list[np.ndarray], markers: list[int],
                plane: MarkerPlane | None = None) -> list[tuple[np.ndarray, float] | None]:
        """Fit codes ``markers`` (-1: any) to ``gray`` from the corners ``quads`` (each in its tag's order).

        Return, for each, the fitted corners (4, 2) px and the fit's correlation, or None. With a
        ``plane`` the fit is made on it (the image resampled onto the square a quad stands for: no lens
        distortion, no perspective: an affine fit); without, in the image (a homography).
        """
        if plane is None:
            fits = [self._ecc(sampled, marker, cv2.MOTION_HOMOGRAPHY) if sampled is not None else None
                    for sampled, marker in zip((_in_image(gray, q) for q in quads), markers)]
            return [None if fit is None else (fit[0] + lo, fit[1]) for fit, lo in
                    zip(fits, (np.maximum(np.floor(q.min(axis=0) - 4.0), 0) for q in quads))]
        if not quads:
            return []
        squares = [_square_on_plane(xy) for xy in plane.to_world(np.reshape(quads, (-1, 2))).reshape(-1, 4, 2)]
        knots = np.column_stack([_GRID, np.ones(len(_GRID))])
        xy = np.concatenate([knots @ square.T for square in squares])
        uv = plane.to_pixels(xy[:, :2] / xy[:, 2:]).reshape(len(quads), len(_KNOTS), len(_KNOTS), 2)
        ends: list[np.ndarray | None] = []
        rhos: list[float] = []
        for square, coarse, marker in zip(squares, uv, markers):
            fit = None
            if np.all(np.isfinite(coarse)):
                u = (_WEIGHTS @ coarse[:, :, 0] @ _WEIGHTS.T).astype(np.float32)  # the lens is smooth: mapped
                v = (_WEIGHTS @ coarse[:, :, 1] @ _WEIGHTS.T).astype(np.float32)  # at knots, interpolated
                patch = cv2.remap(gray, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
                fit = self._ecc((patch.astype(np.float32), _PLANE_START), marker, PLANE_MOTION)
            if fit is None:
                ends.append(None)
                continue
            cell = (fit[0] + 0.5) / FIT_PX - PLANE_PAD_CELLS
            plane_xy = np.column_stack([cell, np.ones(4)]) @ square.T
            ends.append(plane_xy[:, :2] / plane_xy[:, 2:])
            rhos.append(fit[1])
        kept = [e for e in ends if e is not None]
        corners = iter(plane.to_pixels(np.concatenate(kept)).reshape(-1, 4, 2) if kept else [])
        scores = iter(rhos)
        return [None if e is None else (next(corners), next(scores)) for e in ends]

    def _ecc(self, sampled: tuple[np.ndarray, np.ndarray], marker: int,
             motion: int) -> tuple[np.ndarray, float] | None:
        """Fit code ``marker``'s template into ``sampled`` (patch, template-to-patch warp): (patch px corners, rho)."""
        patch, warp = sampled
        start = warp if motion == cv2.MOTION_HOMOGRAPHY else warp[:2]
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, FIT_ITERATIONS, FIT_EPS)
        try:
            rho, warp = cv2.findTransformECC(  # type: ignore[call-overload]  # (the stubs lack mask None + filter)
                self.template(marker), patch, start.astype(np.float32), motion, criteria, None, 1)
        except cv2.error:  # did not converge, or a flat patch
            return None
        if warp.shape[0] == 2:
            warp = np.vstack([warp, [0.0, 0.0, 1.0]])
        corners = _TEMPLATE_CORNERS @ warp.astype(np.float64).T
        if np.any(np.abs(corners[:, 2]) < 1e-9):
            return None
        return corners[:, :2] / corners[:, 2:], float(rho)


def _square_on_plane(xy: np.ndarray) -> np.ndarray:
    """Return the map (3, 3) from tag cells to the plane of the square nearest the corners ``xy`` (4, 2) m."""
    right = (xy[1] - xy[0]) + (xy[2] - xy[3])
    down = (xy[3] - xy[0]) + (xy[2] - xy[1])
    right /= max(float(np.linalg.norm(right)), 1e-12)
    down -= float(down @ right) * right
    down /= max(float(np.linalg.norm(down)), 1e-12)
    cell = float(np.mean(np.hypot(*(np.roll(xy, -1, axis=0) - xy).T))) / 6.0
    centre = xy.mean(axis=0)
    return np.array([[right[0] * cell, down[0] * cell, centre[0] - 3.0 * cell * (right[0] + down[0])],
                     [right[1] * cell, down[1] * cell, centre[1] - 3.0 * cell * (right[1] + down[1])],
                     [0.0, 0.0, 1.0]])


def _knots(side: int) -> tuple[np.ndarray, np.ndarray]:
    """Return knots every ``FIT_PX`` px over 0..side-1 and the (side, knots) linear interpolation weights."""
    knots = np.arange(0.0, side - 1 + FIT_PX, FIT_PX)
    x = np.arange(side, dtype=np.float64)
    k = np.minimum((x // FIT_PX).astype(int), len(knots) - 2)
    t = (x - knots[k]) / FIT_PX
    weights = np.zeros((side, len(knots)))
    weights[np.arange(side), k] = 1.0 - t
    weights[np.arange(side), k + 1] = t
    return knots, weights


def _in_image(gray: np.ndarray, quad: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Return the image crop around ``quad`` (from its corner's px floor - 4, clipped) and the template-to-crop warp."""
    lo = np.maximum(np.floor(quad.min(axis=0) - 4.0), 0).astype(int)
    hi = np.minimum(np.ceil(quad.max(axis=0) + 4.0), [gray.shape[1] - 1, gray.shape[0] - 1]).astype(int)
    if np.any(hi - lo < 8):
        return None
    crop = gray[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1].astype(np.float32)
    shift = np.array([[1.0, 0.0, -lo[0]], [0.0, 1.0, -lo[1]], [0.0, 0.0, 1.0]])
    return crop, shift @ tag_homography(quad, FIT_PX, FIT_QUIET)


_SIDE = int(round((6.0 + 2.0 * PLANE_PAD_CELLS) * FIT_PX))  # the resampled patch (px a side)
_KNOTS, _WEIGHTS = _knots(_SIDE)
_GRID = (np.stack(np.meshgrid(_KNOTS, _KNOTS), axis=-1).reshape(-1, 2) + 0.5) / FIT_PX - PLANE_PAD_CELLS  # cells
_PLANE_START = np.array([[1.0, 0.0, (PLANE_PAD_CELLS - FIT_QUIET) * FIT_PX],
                         [0.0, 1.0, (PLANE_PAD_CELLS - FIT_QUIET) * FIT_PX], [0.0, 0.0, 1.0]])
_A, _B = FIT_QUIET * FIT_PX - 0.5, (FIT_QUIET + 6.0) * FIT_PX - 0.5  # the tag's outer edges in template px
_TEMPLATE_CORNERS = np.array([[_A, _A, 1.0], [_B, _A, 1.0], [_B, _B, 1.0], [_A, _B, 1.0]])


def _normalised(patch: np.ndarray) -> np.ndarray:
    """Return ``patch`` flattened, mean removed, unit length (zeros if it is flat)."""
    v = patch.ravel().astype(np.float32)
    v = v - v.mean()
    norm = float(np.linalg.norm(v))
    return v / norm if norm > 1e-6 else v
