"""Synthetic overhead camera: deterministic frames, robots drawn where the camera projects them, effects."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from flocking_core.checks import ModelError
from flocking_core.ld.robot import load_robot
from flocking_core.vision.camera import CameraModel
from flocking_core.vision.render import Occlusion, RenderConfig, Renderer
from flocking_core.world.layout import load_world

POSES = np.array([[1.0, 1.0, 0.0], [5.5, 1.2, 1.0], [3.2, 5.6, -2.0], [0.6, 6.0, 2.5], [6.1, 5.9, 0.3]])


@pytest.fixture(scope="module")
def camera() -> CameraModel:
    """Return the default lab camera."""
    return CameraModel.default()


@pytest.fixture(scope="module")
def renderer(camera: CameraModel) -> Renderer:
    """Return a position-mode renderer of world obs1 with noise."""
    return Renderer(load_world("obs1"), load_robot(), camera, RenderConfig(seed=3))


def _blobs(image: np.ndarray) -> np.ndarray:
    """Return the centroids (m, 2) px of the bright blobs, holes filled (outer contours)."""
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    mask = (grey > 110).astype(np.uint8)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    moments = [cv2.moments(c) for c in contours if cv2.contourArea(c) > 200]
    return np.array([[m["m10"] / m["m00"], m["m01"] / m["m00"]] for m in moments]).reshape(-1, 2)


def test_deterministic(renderer: Renderer) -> None:
    """Render the same frame identically; a different frame differs only by noise."""
    a = renderer.render(POSES, frame=4)
    b = renderer.render(POSES, frame=4)
    c = renderer.render(POSES, frame=5)
    assert a is not None and b is not None and c is not None
    assert a.shape == (1080, 1920, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.abs(a.astype(int) - c.astype(int)).mean() < 5.0
    other = Renderer(renderer.world, renderer.robot, renderer.camera, RenderConfig(seed=3)).render(POSES, frame=4)
    assert other is not None and np.array_equal(a, other)


def test_robots_drawn_where_projected(renderer: Renderer, camera: CameraModel) -> None:
    """Draw each robot's marker centred (< 0.5 px) on the camera's projection of its pose."""
    image = renderer.render(POSES)
    assert image is not None
    found = _blobs(image)
    expected = camera.project(np.column_stack([POSES[:, :2], np.zeros(len(POSES))]))
    assert len(found) == len(POSES)
    dist = np.hypot(*(found[:, None, :] - expected[None, :, :]).transpose(2, 0, 1))
    assert np.max(np.min(dist, axis=0)) < 0.5


def test_heading_dot_ahead(renderer: Renderer, camera: CameraModel) -> None:
    """Put the heading dot ahead of the centre along the robot's heading."""
    pose = np.array([[3.0, 3.0, 0.7]])
    image = renderer.render(pose)
    assert image is not None
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    count, labels, stats, centroids = cv2.connectedComponentsWithStats((grey > 110).astype(np.uint8))
    areas = stats[1:, cv2.CC_STAT_AREA]
    dot = centroids[1 + int(np.argmin(areas))]
    ahead = camera.project(np.array([[3.0 + 0.045 * np.cos(0.7), 3.0 + 0.045 * np.sin(0.7), 0.0]]))[0]
    assert count == 3 and np.hypot(*(dot - ahead)) < 1.0


def test_aruco_ids_detected(camera: CameraModel) -> None:
    """Draw robot k's ArUco id k, oriented with the robot, detectable by OpenCV, even while moving."""
    cfg = RenderConfig(marker_mode="aruco", seed=1)
    image = Renderer(load_world("obs1"), load_robot(), camera, cfg).render(
        POSES, velocities=np.tile([0.3, 0.0, 0.5], (len(POSES), 1)))
    assert image is not None
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    corners, ids, _ = detector.detectMarkers(image)
    assert ids is not None and sorted(ids.ravel().tolist()) == list(range(len(POSES)))
    for quad, k in zip(corners, ids.ravel()):
        centre = camera.project(np.array([[POSES[k, 0], POSES[k, 1], 0.0]]))[0]
        assert np.hypot(*(quad[0].mean(axis=0) - centre)) < 1.0
        forward = camera.project(np.array([[POSES[k, 0] + np.cos(POSES[k, 2]), POSES[k, 1] + np.sin(POSES[k, 2]),
                                            0.0]]))[0] - centre
        up = quad[0][:2].mean(axis=0) - quad[0][2:].mean(axis=0)  # top edge (corners 0, 1) minus bottom edge
        assert np.dot(up, forward) / (np.linalg.norm(up) * np.linalg.norm(forward)) > 0.99


def test_motion_blur_is_the_mean_over_the_exposure(camera: CameraModel) -> None:
    """Smear a fast robot along its velocity: the frame is the mean of the still frames over the exposure."""
    r = Renderer(load_world("obs1"), load_robot(), camera, RenderConfig(noise_sigma=0.0, exposure_s=0.02))
    pose, velocity = np.array([[3.0, 3.0, 0.3]]), np.array([[4.0, 0.0, 0.0]])  # 8 cm over the exposure
    moving = r.render(pose, velocities=velocity)
    assert moving is not None
    stills = [r.render(pose + t * velocity) for t in np.linspace(-0.01, 0.01, 9)]
    mean = np.mean([s.astype(float) for s in stills if s is not None], axis=0)
    assert np.abs(moving - mean).max() <= 1.0
    still = stills[4]
    assert still is not None and np.abs(moving.astype(int) - still.astype(int)).max() > 100


def test_drops_occlusion_and_lighting(camera: CameraModel) -> None:
    """Drop about the configured share of frames, occlude in the time window, light unevenly."""
    world, robot = load_world("obs1"), load_robot()
    cfg = RenderConfig(drop_probability=0.2, noise_sigma=0.0, seed=2,
                       occlusion=Occlusion(rect=(0.5, 0.5, 1.5, 1.5), start_s=1.0, end_s=2.0))
    r = Renderer(world, robot, camera, cfg)
    frames = [r.render(POSES, frame=f) for f in range(200)]
    drops = [f for f, img in enumerate(frames) if img is None]
    assert 20 <= len(drops) <= 60 and drops == [f for f in range(200) if r.render(POSES, frame=f) is None]
    visible = {f: img for f, img in enumerate(frames) if img is not None}
    inside, outside = next(f for f in visible if 30 <= f < 60), next(f for f in visible if f < 30)
    assert len(_blobs(visible[inside])) == len(POSES) - 1  # robot 0 at (1, 1) is hidden
    assert len(_blobs(visible[outside])) == len(POSES)
    floor = visible[outside][:, :, 0]
    left, right = camera.project(np.array([[1.5, 3.35, 0.0], [5.2, 3.35, 0.0]])).astype(int)
    assert floor[left[1], left[0]] > floor[right[1], right[0]]  # the gradient darkens to the right


def test_bad_input() -> None:
    """Reject a bad config or poses with a clear message."""
    with pytest.raises(ModelError, match="marker_mode"):
        RenderConfig(marker_mode="qr")
    with pytest.raises(ModelError, match="drop_probability"):
        RenderConfig(drop_probability=2.0)
    small = CameraModel.default(width=320, height=180)
    r = Renderer(load_world("obs1"), load_robot(), small, RenderConfig())
    with pytest.raises(ValueError, match="shape"):
        r.render(np.zeros((3, 2)))
    assert r.render(np.array([[20.0, 20.0, 0.0]])) is not None  # a robot outside the view draws nothing
