"""Position markers detected under a lab's viewing conditions (vision/conditions/lab_conditions.yaml), rendered.

Real OpenCV on rendered 1080p frames (a frame or two per condition): every robot the occluder does not
touch is detected within the targets; no bias at the image's edge under tilt and a strong lens; a
partly hidden marker gives no detection or a correct one, never a wrong heading.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from flocking_core.ld.robot import load_robot
from flocking_core.vision.camera import Calibration
from flocking_core.vision.conditions import load_conditions
from flocking_core.vision.detect import make_detector
from flocking_core.vision.render import Occlusion, RenderConfig, Renderer
from flocking_core.world.layout import load_world

XY = [(0.4, 0.4), (1.0, 1.0), (3.35, 3.35), (6.3, 0.4), (0.4, 6.3), (6.3, 6.3), (2.0, 5.0), (5.0, 2.0), (1.8, 2.6),
      (4.6, 4.8)]
POSES = np.array([[x, y, -3.0 + 0.61 * k] for k, (x, y) in enumerate(XY)])
VELOCITIES = np.column_stack([0.25 * np.cos(POSES[:, 2]), 0.25 * np.sin(POSES[:, 2]), np.full(len(XY), 0.4)])
CONDITIONS = load_conditions()


def wrap_deg(a: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped to [-180, 180) degrees."""
    return np.degrees((np.asarray(a) + math.pi) % (2 * math.pi) - math.pi)


def errors(found: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return each robot's distance (m) to its nearest detection (inf if none) and that one's heading error (deg)."""
    if len(found) == 0:
        return np.full(len(truth), np.inf), np.full(len(truth), np.nan)
    dist = np.hypot(truth[:, None, 0] - found[None, :, 0], truth[:, None, 1] - found[None, :, 1])
    nearest = dist.argmin(axis=1)
    return dist.min(axis=1), np.abs(wrap_deg(found[nearest, 2] - truth[:, 2]))


@pytest.mark.parametrize("name", list(CONDITIONS))
def test_every_visible_robot_within_the_targets(name: str) -> None:
    condition = CONDITIONS[name]
    world, robot = load_world("obs1"), load_robot()
    camera = condition.camera.camera(world.arena_side)
    renderer = Renderer(world, robot, camera, condition.render_config("position", seed=5))
    detect = make_detector("position", Calibration.from_camera(camera))
    from flock_bench.markers import occluded

    crossing = [f for f in range(30, 400, 5) if occluded(renderer, POSES, f).any()]
    frames = (crossing[len(crossing) // 2], crossing[len(crossing) // 2] + 1) if crossing else (150, 151)
    for frame in frames:  # with an arm: while it is over a robot
        image = renderer.render(POSES, VELOCITIES, frame)
        assert image is not None
        found, _ = detect(image)
        dist, heading = errors(found, POSES)
        hidden = occluded(renderer, POSES, frame)
        seen = ~hidden
        if name == "worst_case":  # everything at once: at the far corners (70 px/m) a marker may be missed or
            seen &= dist < 0.05   # its 1.3 px heading ring lost in the blur (NaN: no heading, not a wrong one)
            assert seen.sum() >= (~hidden).sum() - 1 and np.isnan(heading[seen]).sum() <= 2
            seen &= np.isfinite(heading)
        assert (dist[seen] < 0.004).all(), (name, frame, dist * 1000)
        worst = name == "worst_case"  # known limit (docs/TRACKER.md): a dim, blurred marker beside the arm
        assert (heading[seen] < (8.0 if worst else 4.0)).all(), (name, frame, heading)
        assert math.sqrt(np.mean(dist[seen] ** 2)) < 0.003
        assert math.sqrt(np.mean(heading[seen] ** 2)) < (3.0 if worst else 2.0)
        if not worst:  # hidden: no detection, or a right one
            assert not (hidden & (dist < 0.05) & ((dist > 0.004) | (heading > 5.0))).any()
        far = np.hypot(POSES[None, :, 0] - found[:, None, 0], POSES[None, :, 1] - found[:, None, 1]).min(axis=1)
        assert (far < 0.05).all(), f"{name}: false blobs at {found[far >= 0.05, :2]}"
    assert bool(crossing) == (condition.occlusion is not None)


def test_no_centre_bias_at_the_image_edge_under_tilt_and_lens() -> None:
    condition = CONDITIONS["tilted_wide_lens"]
    world = load_world("obs1")
    camera = condition.camera.camera(world.arena_side)
    config = RenderConfig(noise_sigma=0.0, lighting=0.0, motion_blur=False)
    renderer = Renderer(world, load_robot(), camera, config)
    detect = make_detector("position", Calibration.from_camera(camera))
    corners = np.array([[0.2, 0.2], [6.5, 0.2], [0.2, 6.5], [6.5, 6.5], [3.35, 6.5], [0.2, 3.35]])
    uv = camera.project(np.column_stack([corners, np.zeros(len(corners))]))
    assert np.hypot(uv[:, 0] - 959.5, uv[:, 1] - 539.5).min() > 400  # the arena's corners and edges
    assert np.hypot(uv[:, 0] - 959.5, uv[:, 1] - 539.5).max() > 580
    offsets = []
    for heading in np.linspace(-math.pi, math.pi, 8, endpoint=False):
        poses = np.column_stack([corners, np.full(len(corners), heading)])
        image = renderer.render(poses)
        assert image is not None
        found, _ = detect(image)
        dist = np.hypot(poses[:, None, 0] - found[None, :, 0], poses[:, None, 1] - found[None, :, 1])
        assert (dist.min(axis=1) < 0.05).all()
        offset = found[dist.argmin(axis=1), :2] - corners
        offset[dist.min(axis=1) >= 0.05] = np.nan
        offsets.append(offset)
    bias = np.nanmean(offsets, axis=0)  # (corners, 2): the mean error over the headings, m
    assert np.hypot(bias[:, 0], bias[:, 1]).max() < 0.001, bias * 1000


@pytest.mark.parametrize("level", [60, 170])
@pytest.mark.parametrize("side", ["x", "-x", "y", "-y"])
def test_a_partly_hidden_marker_gives_no_detection_or_a_right_one(level: int, side: str) -> None:
    world = load_world("obs1")
    from flocking_core.vision.camera import CameraModel

    camera = CameraModel.default(world.arena_side)
    detect = make_detector("position", Calibration.from_camera(camera))
    pose = np.array([[3.3, 3.4, 0.7]])
    outcomes = []
    for cut in (-0.6, -0.2, 0.2, 0.5, 0.8, 0.95):  # the occluder's edge, in disc radii from the centre
        edge = cut * 0.10
        rect = {"x": (3.3 + edge, 2.0, 5.0, 5.0), "-x": (1.0, 2.0, 3.3 - edge, 5.0),
                "y": (2.0, 3.4 + edge, 5.0, 5.0), "-y": (2.0, 1.0, 5.0, 3.4 - edge)}[side]
        config = RenderConfig(seed=4, occlusion=Occlusion(rect=rect, height=0.0, level=level))
        image = Renderer(world, load_robot(), camera, config).render(pose)
        assert image is not None
        found, _ = detect(image)
        dist, heading = errors(found, pose)
        near = dist[0] < 0.15
        if near:
            assert dist[0] < 0.003 and (np.isnan(heading[0]) or heading[0] < 5.0), (side, cut, dist, heading)
        outcomes.append(near)
    assert not any(outcomes[:3])  # hidden beyond a fifth of the disc: no detection
