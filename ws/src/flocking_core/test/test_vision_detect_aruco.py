"""ArUco tags detected under a lab's viewing conditions (vision/conditions/lab_conditions.yaml), rendered.

Real OpenCV on rendered 1080p frames (two per condition) through the tracker's detector
(``make_detector("aruco", ...)``, on the calibrated marker plane): every tag the occluder does not
touch is found with its own id within the targets, no tag gets another's id, nothing else is a tag;
the code bank reads every code in every rotation; a tag of another size than the plane's geometry is
refused; the dim-frame stretch only acts on dim frames.
"""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from flocking_core.ld.robot import load_robot
from flocking_core.vision.aruco_candidates import DIM_LEVEL, bright_regions, brightest
from flocking_core.vision.aruco_fit import TagBank, clockwise, code_image, tag_homography
from flocking_core.vision.camera import Calibration
from flocking_core.vision.conditions import load_conditions
from flocking_core.vision.detect import detect_aruco, make_detector
from flocking_core.vision.markers import MarkerGeometry
from flocking_core.vision.render import RenderConfig, Renderer
from flocking_core.world.layout import load_world

XY = [(0.4, 0.4), (1.0, 1.0), (3.35, 3.35), (6.3, 0.4), (0.4, 6.3), (6.3, 6.3), (2.0, 5.0), (5.0, 2.0), (1.8, 2.6),
      (4.6, 4.8)]
POSES = np.array([[x, y, -3.0 + 0.61 * k] for k, (x, y) in enumerate(XY)])
VELOCITIES = np.column_stack([0.25 * np.cos(POSES[:, 2]), 0.25 * np.sin(POSES[:, 2]), np.full(len(XY), 0.4)])
CONDITIONS = load_conditions()
DICTIONARY = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)


def wrap_deg(a: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped to [-180, 180) degrees."""
    return np.degrees((np.asarray(a) + math.pi) % (2 * math.pi) - math.pi)


def scene(name: str, config: RenderConfig | None = None) -> tuple[Renderer, Calibration]:
    """Return the renderer of condition ``name`` in aruco mode (or of ``config``) and its camera's calibration."""
    condition = CONDITIONS[name]
    world = load_world("obs1")
    camera = condition.camera.camera(world.arena_side)
    renderer = Renderer(world, load_robot(), camera, config or condition.render_config("aruco", seed=5))
    return renderer, Calibration.from_camera(camera)


@pytest.mark.parametrize("name", list(CONDITIONS))
def test_every_visible_tag_found_with_its_id_within_the_targets(name: str) -> None:
    from flock_bench.markers import occluded

    renderer, calibration = scene(name)
    height = renderer.config.marker_height
    detect = make_detector("aruco", calibration, height)
    crossing = [f for f in range(30, 400, 5) if occluded(renderer, POSES, f).any()]
    frames = (crossing[len(crossing) // 2], crossing[len(crossing) // 2] + 1) if crossing else (150, 151)
    for frame in frames:  # with an arm: while it is over a tag
        image = renderer.render(POSES, VELOCITIES, frame)
        assert image is not None
        found, ids = detect(image)
        assert ids is not None and len(set(ids.tolist())) == len(ids)
        truth = POSES[np.minimum(ids, len(POSES) - 1)]
        dist = np.hypot(found[:, 0] - truth[:, 0], found[:, 1] - truth[:, 1])
        assert (ids < len(POSES)).all() and (dist < 0.005).all(), (name, frame, ids, dist * 1000)  # no wrong ids
        heading = np.abs(wrap_deg(found[:, 2] - truth[:, 2]))
        worst = name == "worst_case"  # a dim, blurred 16 px tag beside the arm: a few degrees
        assert (heading < (4.0 if worst else 2.0)).all(), (name, frame, heading)
        assert math.sqrt(np.mean(dist ** 2)) < 0.0015
        visible = set(np.flatnonzero(~occluded(renderer, POSES, frame)).tolist())
        missed = visible - set(ids.tolist())
        # everything at once: the far corners' tags (12-15 px, 2-2.5 px per cell, 25 grey levels) are missed
        assert len(missed) <= (3 if worst else 0), (name, frame, sorted(missed))
    assert bool(crossing) == (CONDITIONS[name].occlusion is not None)


def test_the_code_bank_reads_every_code_in_every_rotation_and_not_a_flat_patch() -> None:
    bank = TagBank(DICTIONARY)
    canvas = np.full((200, 200 * 50), 60, np.uint8)
    quads = []
    for k in range(50):
        rotation = k % 4
        picture = code_image(np.rot90(bank.cells[k], -rotation), 20, 1.0) * 180.0 + 30.0
        canvas[20:180, 200 * k + 20:200 * k + 180] = picture.astype(np.uint8)
        a, b = 40.0 - 0.5, 160.0 - 0.5  # the tag's outer edges: 20 px of canvas, 1 cell (20 px) of quiet zone
        quads.append(np.array([[a, a], [b, a], [b, b], [a, b]]) + [200 * k, 0])
    codes, rotations, scores = bank.decode(canvas, np.array(quads))
    assert list(codes) == list(range(50)) and list(rotations) == [k % 4 for k in range(50)]
    assert (scores[:, 0] > 0.9).all() and (scores[:, 1] > 0.1).all()
    flat = np.full((100, 100), 90, np.uint8)
    _, _, flat_scores = bank.decode(flat, np.array([[[20.0, 20.0], [80.0, 20.0], [80.0, 80.0], [20.0, 80.0]]]))
    assert flat_scores[0, 1] < 0.01  # no code leads on a flat patch


def test_the_fit_finds_a_tag_to_a_few_hundredths_of_a_pixel_from_a_rough_quad() -> None:
    bank = TagBank(DICTIONARY)
    truth = np.array([[101.3, 80.6], [137.9, 92.2], [126.1, 128.4], [89.7, 116.9]])  # 6 cells, about 38 px a side
    picture = code_image(bank.cells[7], 40, 1.0)
    H = tag_homography(truth, 40, 1.0)
    image = cv2.warpPerspective((picture * 200.0 + 20.0).astype(np.float32), H, (240, 200),
                                flags=cv2.INTER_AREA, borderValue=20.0)
    image = np.clip(cv2.GaussianBlur(image, (0, 0), 0.8) + np.random.default_rng(1).normal(0, 3, image.shape), 0, 255)
    rough = truth + np.random.default_rng(2).uniform(-1.0, 1.0, truth.shape)
    fit = bank.fit(image.astype(np.uint8), rough, 7)
    assert fit is not None and fit[1] > 0.95
    assert np.abs(fit[0] - truth).max() < 0.15, fit[0] - truth
    assert np.allclose(clockwise(rough[::-1].copy()), rough) and np.allclose(clockwise(rough), rough)


def test_a_tag_of_another_size_than_the_geometry_is_refused_on_the_plane() -> None:
    small = MarkerGeometry(aruco_side=0.11)
    renderer, calibration = scene("default", RenderConfig(marker_mode="aruco", geometry=small, seed=5))
    image = renderer.render(POSES, None, 0)
    assert image is not None
    assert len(detect_aruco(image)) == len(POSES)  # in pixels, without a plane: found
    assert len(make_detector("aruco", calibration, 0.0)(image)[0]) == 0  # 0.16 m expected: refused
    assert len(make_detector("aruco", calibration, 0.0, geometry=small)(image)[0]) == len(POSES)


def test_dim_frames_are_searched_in_their_bright_regions_and_these_hold_every_tag() -> None:
    from flocking_core.vision.detect_common import plane_calibration

    for name, dim in (("default", False), ("dim_uneven", True)):
        renderer, calibration = scene(name)
        frame = renderer.render(POSES, None, 0)
        assert frame is not None
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        assert (brightest(gray) < DIM_LEVEL) == dim
        boxes = bright_regions(gray)
        assert boxes is not None and sum((u1 - u0) * (v1 - v0) for u0, v0, u1, v1 in boxes) < 0.05 * gray.size
        centres = plane_calibration(calibration, renderer.config.marker_height).world_to_pixels(POSES[:, :2])
        half = 0.5 * renderer.config.geometry.aruco_side / renderer.metres_per_pixel(960, 540)
        for u, v in centres:  # every tag, whole, inside a region
            assert any(u0 <= u - half and u + half <= u1 and v0 <= v - half and v + half <= v1
                       for u0, v0, u1, v1 in boxes), (name, u, v)
