"""Marker detection on small synthetic frames drawn with cv2, and detections to world coordinates."""
import math

import cv2
import numpy as np
import pytest

from flocking_core.vision.camera import Calibration, CameraModel
from flocking_core.vision.detect import Detection, FrameError, PositionConfig, detect_aruco, detect_position, to_world

# Discs of the default 1080p camera: radius about 14 px; heading dots of radius 4 px.
BODIES = [(120.0, 100.0, 0.3), (300.5, 210.25, 2.0), (500.0, 120.0, -1.2), (610.0, 330.0, math.pi)]


def floor(width=720, height=420, gradient=90.0, sigma=6.0, seed=1):
    """Return a dark uint8 floor with a left-to-right lighting gradient and Gaussian noise (grey levels)."""
    rng = np.random.default_rng(seed)
    base = 25.0 + gradient * np.linspace(0.0, 1.0, width)[None, :] * np.ones((height, 1))
    return base + rng.normal(0.0, sigma, (height, width))


def draw_robots(style, gradient=90.0, sigma=6.0):
    """Draw the BODIES as discs with a heading dot inside: 'hole' (dark) or 'ring' (a bright dot in a dark ring)."""
    canvas = floor(gradient=gradient, sigma=0.0)
    shift = 4  # sub-pixel drawing
    for u, v, a in BODIES:
        body = np.zeros_like(canvas, dtype=np.uint8)
        cv2.circle(body, (round(u * 16), round(v * 16)), 14 * 16, 255, -1, cv2.LINE_AA, shift)
        canvas = np.maximum(canvas, body / 255.0 * 230.0)
        du, dv = u + 6.0 * math.cos(a), v + 6.0 * math.sin(a)
        for radius, colour in ((5.5, 20.0), (3.0, 230.0)) if style == "ring" else ((4.0, 20.0),):
            dot = np.zeros_like(canvas, dtype=np.uint8)
            cv2.circle(dot, (round(du * 16), round(dv * 16)), round(radius * 16), 255, -1, cv2.LINE_AA, shift)
            canvas = np.where(dot > 128, colour, canvas)
    canvas += np.random.default_rng(2).normal(0.0, sigma, canvas.shape)
    return cv2.cvtColor(np.clip(canvas, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)


def match(found, truth, tol):
    """Return, for each truth (u, v, a), the nearest detection within ``tol`` px; fail if any is missing."""
    out = []
    for u, v, _ in truth:
        dist = [math.hypot(d.u - u, d.v - v) for d in found]
        k = int(np.argmin(dist))
        assert dist[k] < tol, (u, v, found)
        out.append(found[k])
    return out


def angle_error(a, b):
    """Return |a - b| wrapped to [0, pi]."""
    return abs(math.atan2(math.sin(a - b), math.cos(a - b)))


@pytest.mark.parametrize("style", ["hole", "ring"])
def test_position_mode_finds_every_disc_and_heading_under_gradient_and_noise(style):
    image = draw_robots(style)
    found = detect_position(image)
    assert len(found) == len(BODIES)
    for det, (_, _, a) in zip(match(found, BODIES, 0.5), BODIES):
        assert det.marker_id == -1 and det.area_px > 400
        assert angle_error(det.heading_px, a) < math.radians(6)


def test_position_mode_grey_input_and_no_dot_gives_nan_heading():
    canvas = floor(sigma=3.0).clip(0, 255).astype(np.uint8)
    cv2.circle(canvas, (200, 200), 14, 230, -1, cv2.LINE_AA)
    (det,) = detect_position(canvas)
    assert math.hypot(det.u - 200, det.v - 200) < 0.3 and math.isnan(det.heading_px)


def test_black_and_uniform_frames_give_no_detections():
    assert detect_position(np.zeros((1080, 1920, 3), np.uint8)) == []
    assert detect_aruco(np.zeros((1080, 1920, 3), np.uint8)) == []
    assert detect_position(np.full((200, 300), 255, np.uint8)) == []


def test_noise_gradient_and_dim_obstacles_are_not_markers():
    canvas = floor(sigma=8.0)
    canvas[100:160, 200:420] += 40.0  # an obstacle, 40 grey levels above the floor
    cv2.circle(canvas, (600, 300), 25, 120.0, -1)
    assert detect_position(np.clip(canvas, 0, 255).astype(np.uint8)) == []


@pytest.mark.parametrize("frame, message", [
    (np.zeros((100, 100, 3), np.float32), "uint8"),
    (np.zeros((100, 100, 2), np.uint8), "shape"),
    (np.zeros((100,), np.uint8), "shape"),
    (np.zeros((4, 4), np.uint8), "too small"),
    ("not an image", "numpy array"),
])
def test_bad_frames_raise_frame_error(frame, message):
    with pytest.raises(FrameError, match=message):
        detect_position(frame)
    with pytest.raises(FrameError, match=message):
        detect_aruco(frame)


def test_bad_config_and_dictionary_are_rejected():
    with pytest.raises(ValueError, match="odd"):
        PositionConfig(window_px=100)
    with pytest.raises(ValueError, match="min_dot_px"):
        PositionConfig(min_dot_px=500.0)
    with pytest.raises(ValueError, match="PositionConfig.edge_level"):
        PositionConfig(edge_level=1.5)
    with pytest.raises(ValueError, match="PositionConfig.window_px must be an integer"):
        PositionConfig(window_px=101.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown ArUco dictionary"):
        detect_aruco(np.zeros((50, 50), np.uint8), "DICT_NOPE")


def aruco_frame(markers, side=40.0):
    """Draw ArUco tags (id, u, v, image angle rad of the tag's up edge) warped onto a noisy lit floor."""
    canvas = np.clip(floor(sigma=0.0) + 60, 0, 255).astype(np.uint8)
    tag_px = 60
    for marker, u, v, a in markers:
        tag = cv2.aruco.generateImageMarker(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), marker, tag_px)
        tile = cv2.copyMakeBorder(tag, 10, 10, 10, 10, cv2.BORDER_CONSTANT, value=255)
        n = tile.shape[0]
        up = np.array([math.cos(a), math.sin(a)])
        right = np.array([-up[1], up[0]])  # the tag's +x, image clockwise from up
        scale = side / tag_px
        e0, e1 = 9.5, 9.5 + tag_px  # the tag's outer edges (pixel centres are integers)
        src = np.array([[e0, e0], [e1, e0], [e1, e1], [e0, e1]], np.float32)
        dst = np.array([np.array([u, v]) + scale * (x * right + y * up) for x, y in
                        ((-30, 30), (30, 30), (30, -30), (-30, -30))], np.float32)
        H = cv2.getPerspectiveTransform(src, dst)
        warped = cv2.warpPerspective(tile, H, (canvas.shape[1], canvas.shape[0]), flags=cv2.INTER_LINEAR,
                                     borderValue=0)
        inside = cv2.warpPerspective(np.full((n, n), 255, np.uint8), H, (canvas.shape[1], canvas.shape[0]))
        canvas = np.where(inside > 128, warped, canvas)
    noisy = canvas + np.random.default_rng(3).normal(0.0, 4.0, canvas.shape)
    return cv2.cvtColor(np.clip(noisy, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)


def test_aruco_mode_gives_ids_centres_and_headings():
    truth = [(0, 120.0, 110.0, -math.pi / 2), (3, 330.3, 220.7, 0.4), (7, 560.0, 150.0, 2.5), (9, 600.0, 330.0, -2.0)]
    found = {d.marker_id: d for d in detect_aruco(aruco_frame(truth))}
    assert sorted(found) == [0, 3, 7, 9]
    for marker, u, v, a in truth:
        d = found[marker]
        assert math.hypot(d.u - u, d.v - v) < 0.5
        assert angle_error(d.heading_px, a) < math.radians(2)
        assert 1200 < d.area_px < 1800


def test_to_world_inverts_the_camera_on_the_marker_plane():
    camera = CameraModel.default()
    cal = Calibration.from_camera(camera)
    rng = np.random.default_rng(4)
    xy = rng.uniform(0.2, 6.5, (20, 2))
    heading = rng.uniform(-math.pi, math.pi, 20)
    top = 0.12  # marker height above the floor, m
    centre = camera.project(np.column_stack([xy, np.full(20, top)]))
    ahead = camera.project(np.column_stack([xy + 0.01 * np.column_stack([np.cos(heading), np.sin(heading)]),
                                            np.full(20, top)]))
    dets = [Detection(c[0], c[1], math.atan2(f[1] - c[1], f[0] - c[0]), k, 600.0)
            for k, (c, f) in enumerate(zip(centre, ahead))]
    dets.append(Detection(centre[0, 0], centre[0, 1], math.nan, -1, 600.0))
    poses, ids = to_world(dets, cal, height=top)
    assert np.allclose(poses[:20, :2], xy, atol=1e-6)
    assert max(angle_error(p, h) for p, h in zip(poses[:20, 2], heading)) < math.radians(0.2)
    assert np.isnan(poses[20, 2]) and list(ids) == list(range(20)) + [-1]
    floor_poses, _ = to_world(dets, cal)  # the floor plane: markers off-axis land centimetres off
    assert np.max(np.hypot(*(floor_poses[:20, :2] - xy).T)) > 0.03
    empty, none = to_world([], cal)
    assert empty.shape == (0, 3) and none.shape == (0,)


@pytest.mark.parametrize("mode", ["position", "aruco"])
def test_all_ten_robots_of_a_rendered_obs1_start_frame(mode):
    from flocking_core.ld.robot import load_robot
    from flocking_core.vision.render import RenderConfig, Renderer
    from flocking_core.world.geometry import start_poses
    from flocking_core.world.layout import with_robot_count

    world, robot = with_robot_count("obs1", 10), load_robot("moorebot")
    camera = CameraModel.default(world.arena_side)
    config = RenderConfig(marker_mode=mode, seed=3)
    truth = start_poses(world, robot, 7)
    frame = Renderer(world, robot, camera, config).render(truth, frame=0)
    assert frame is not None
    found = detect_position(frame) if mode == "position" else detect_aruco(frame)
    assert len(found) == 10
    projected = camera.project(np.column_stack([truth[:, :2], np.full(10, config.marker_height)]))
    dets = match(found, [(u, v, 0.0) for u, v in projected], 1.0)
    if mode == "aruco":
        assert [d.marker_id for d in dets] == list(range(10))
    poses, _ = to_world(dets, Calibration.from_camera(camera), config.marker_height)
    assert np.max(np.hypot(*(poses[:, :2] - truth[:, :2]).T)) < 0.005
    assert max(angle_error(p, h) for p, h in zip(poses[:, 2], truth[:, 2])) < math.radians(3)
