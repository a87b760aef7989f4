"""Tracking by position on synthetic detection streams: crossings, occlusions, extras, misses, jumps."""
from __future__ import annotations

import math
from typing import Callable

import numpy as np
import pytest

from flocking_core.vision.track import COASTING, LOST, TRACKED, PositionTracker, TrackerConfig

FPS = 30.0


def crossing_paths(frames: int = 90, speed: float = 0.3) -> np.ndarray:
    """Two robots driving straight through each other's path: poses (frames, 2, 3)."""
    t = np.arange(frames) / FPS
    a = np.column_stack([t * speed, t * speed, np.full(frames, math.pi / 4)])
    b = np.column_stack([t * speed, 0.9 - t * speed, np.full(frames, -math.pi / 4)])
    return np.stack([a, b], axis=1)


def run(tracker: PositionTracker, truth: np.ndarray, drop=lambda f, k: False, noise: float = 0.002,
        shuffle: bool = True) -> list:
    """Feed noisy, shuffled detections of ``truth`` to ``tracker``; drop(frame, robot) removes one."""
    rng = np.random.default_rng(3)
    frames = []
    for f, poses in enumerate(truth):
        det = np.array([p for k, p in enumerate(poses) if not drop(f, k)]).reshape(-1, 3)
        det[:, :2] += rng.normal(0.0, noise, det[:, :2].shape)
        if shuffle:
            det = det[rng.permutation(len(det))]
        frames.append(tracker.update(f / FPS, det))
    return frames


def errors(frames: list, truth: np.ndarray) -> np.ndarray:
    """Position error (frames, n) of each track against its own robot (NaN when LOST)."""
    return np.array([np.hypot(*(fr.poses[:, :2] - tr[:, :2]).T) for fr, tr in zip(frames, truth)])


def test_crossing_keeps_identities():
    truth = crossing_paths()
    frames = run(PositionTracker(truth[0]), truth)
    assert np.nanmax(errors(frames, truth)) < 0.02
    assert all((fr.state == TRACKED).all() for fr in frames)


def test_short_occlusion_coasts_and_recovers():
    truth = crossing_paths()
    occluded = range(40, 50)  # 0.33 s < coast_s, across the crossing
    frames = run(PositionTracker(truth[0]), truth, drop=lambda f, k: k == 0 and f in occluded)
    assert frames[45].state[0] == COASTING and frames[45].age_s[0] > 0.1
    assert frames[45].state[1] == TRACKED
    assert np.nanmax(errors(frames, truth)) < 0.03
    assert (frames[-1].state == TRACKED).all()


def test_long_occlusion_is_lost_then_reacquired_unambiguously():
    truth = crossing_paths(150)
    frames = run(PositionTracker(truth[0]), truth, drop=lambda f, k: k == 0 and 60 <= f < 90)  # 1 s
    assert frames[80].state[0] == LOST and np.isnan(frames[80].poses[0]).all()
    assert frames[80].state[1] == TRACKED
    assert (frames[-1].state == TRACKED).all()
    assert np.nanmax(errors(frames, truth)) < 0.03


def test_lost_track_never_takes_another_robots_detection():
    truth = crossing_paths(120)
    # robot 0 disappears for good just before the crossing; robot 1's detection passes near its last position
    frames = run(PositionTracker(truth[0]), truth, drop=lambda f, k: k == 0 and f >= 40)
    assert (np.array([fr.state[0] for fr in frames[60:]]) == LOST).all()
    assert all(fr.detection[0] == -1 for fr in frames[60:])
    assert np.nanmax(errors(frames, truth)[:, 1]) < 0.02


def test_extra_detection_is_ignored_and_counted():
    truth = crossing_paths()
    tracker = PositionTracker(truth[0])
    frame = None
    for f, poses in enumerate(truth):
        det = np.vstack([poses, [[2.0, 2.0, math.nan], [poses[0, 0] + 0.4, poses[0, 1], 0.0]]])
        frame = tracker.update(f / FPS, det)
        assert frame.extra == 2
        assert np.allclose(frame.poses[:, :2], poses[:, :2])
    assert frame is not None and tracker.extra_total == 2 * len(truth)


def test_fewer_detections_than_robots():
    truth = crossing_paths(30)
    frames = run(PositionTracker(truth[0]), truth, drop=lambda f, k: k == 1)
    assert frames[10].state[1] == COASTING and frames[-1].state[1] == LOST
    assert (np.array([fr.state[0] for fr in frames]) == TRACKED).all()


def test_jump_beyond_gate_is_not_followed():
    poses = np.array([[1.0, 1.0, 0.0], [3.0, 1.0, 0.0]])
    tracker = PositionTracker(poses, TrackerConfig(reacquire_m=0.3))
    jumped = poses.copy()
    jumped[0, 0] += 1.0  # 1 m in one frame: beyond the gate and the re-acquisition radius
    frames = [tracker.update(k / FPS, jumped) for k in range(1, 40)]
    assert frames[0].state[0] == COASTING and frames[0].extra == 1
    assert frames[-1].state[0] == LOST and all(fr.detection[0] == -1 for fr in frames)
    assert (frames[-1].state[1] == TRACKED)


def test_aruco_ids_are_used_directly():
    truth = crossing_paths()
    tracker = PositionTracker(truth[0])
    for f, poses in enumerate(truth):
        order = np.array([1, 0]) if f % 2 else np.array([0, 1])
        frame = tracker.update(f / FPS, poses[order], ids=order)
        assert np.allclose(frame.poses, poses)
    lost = tracker.update(4.0, np.zeros((0, 3)), ids=np.zeros(0))
    assert (lost.state == LOST).all()
    back = tracker.update(4.1, np.array([[0.0, 0.0, 1.0], [5.0, 5.0, 0.0]]), ids=np.array([1, 7]))
    assert back.state[1] == TRACKED and back.extra == 1 and back.state[0] == LOST


def test_heading_from_motion_without_marker():
    t = np.arange(30) / FPS
    poses = np.column_stack([t * 0.2, t * 0.2, np.full(30, math.nan)])[:, None, :]
    tracker = PositionTracker(np.array([[0.0, 0.0, math.nan]]), TrackerConfig(heading_from="auto"))  # not known
    frame = None
    for k in range(30):
        frame = tracker.update(t[k], poses[k])
    assert frame is not None and abs(frame.poses[0, 2] - math.pi / 4) < 1e-6


def test_bad_input():
    with pytest.raises(ValueError, match="initial_poses"):
        PositionTracker(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="gate_m"):
        TrackerConfig(gate_m=-1.0)
    tracker = PositionTracker(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="detections"):
        tracker.update(0.1, np.zeros((2, 2)))
    tracker.update(0.2, np.zeros((0, 3)))
    with pytest.raises(ValueError, match="earlier"):
        tracker.update(0.1, np.zeros((0, 3)))


def test_ten_robots_of_an_engine_trial_keep_their_identities():
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec

    trajectory = BatchEngine("obs1").run([TrialSpec(seed=4, timeout=30.0, record=True)])[0].trajectory
    assert trajectory is not None
    t = np.arange(0.0, trajectory.time[-1], 1.0 / FPS)
    truth = np.stack([np.column_stack([np.interp(t, trajectory.time, trajectory.poses[:, k, c]) for c in range(3)])
                      for k in range(trajectory.poses.shape[1])], axis=1)
    tracker = PositionTracker(truth[0])
    rng = np.random.default_rng(5)
    for f, poses in enumerate(truth):
        det = poses + np.column_stack([rng.normal(0.0, 0.003, (len(poses), 2)), np.zeros(len(poses))])
        # robot 3 is occluded for 0.3 s twice; the detections come in a random order
        keep = np.ones(len(poses), bool)
        keep[3] = not (100 <= f < 109 or 400 <= f < 409)
        frame = tracker.update(t[f], det[keep][rng.permutation(int(keep.sum()))])
        assert (frame.state != LOST).all()
        error = np.hypot(*(frame.poses[:, :2] - poses[:, :2]).T)
        assert error[frame.state == TRACKED].max() < 0.015 and error.max() < 0.06


def sweep_under_a_bar(frames: int = 240) -> tuple[np.ndarray, Callable[[int, int], bool]]:
    """Six robots of a flock (0.26 m apart, 0.2 m/s along +x, slowly turning) and a bar sweeping back over them.

    The bar (0.15 m wide, moving -x at 0.35 m/s) hides each robot for about a second (longer than
    ``coast_s``), neighbours one after another: each re-appears while its neighbours are lost.
    """
    grid = np.array([[0.0, 0.0], [0.26, 0.0], [0.52, 0.0], [0.0, 0.26], [0.26, 0.26], [0.52, 0.26]]) + 1.0
    t = np.arange(frames) / FPS
    heading = 0.15 * np.sin(t / 3.0)
    x = np.cumsum(0.2 * np.cos(heading)) / FPS
    y = np.cumsum(0.2 * np.sin(heading)) / FPS
    truth = np.stack([np.column_stack([gx + x, gy + y, heading]) for gx, gy in grid], axis=1)
    bar_x = 2.6 - 0.35 * t

    def hidden(f: int, k: int) -> bool:
        return bool(abs(truth[f, k, 0] - bar_x[f]) < 0.075 + 0.1)  # the bar plus the marker's radius

    return truth, hidden


def test_a_bar_sweeping_over_a_flock_never_swaps_and_every_robot_comes_back():
    truth, hidden = sweep_under_a_bar()
    frames = run(PositionTracker(truth[0]), truth, drop=hidden)
    assert any(fr.state.tolist().count(LOST) >= 2 for fr in frames)  # neighbours lost at once
    for f, fr in enumerate(frames):
        seen = fr.state == TRACKED
        error = np.hypot(*(fr.poses[seen, :2] - truth[f, seen, :2]).T)
        assert error.size == 0 or error.max() < 0.05, f"frame {f}: a track is on another robot"
    assert (frames[-1].state == TRACKED).all()
