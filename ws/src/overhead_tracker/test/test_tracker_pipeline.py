"""The tracker's ROS-free pipeline: stand-in detectors, rendered frames, the sensing rule and the statistics."""
from __future__ import annotations

import numpy as np
import pytest

from flocking_core.ld.robot import load_robot
from flocking_core.vision.camera import Calibration, CameraModel
from flocking_core.vision.detect import make_detector
from flocking_core.vision.render import RenderConfig, Renderer
from flocking_core.vision.track import COASTING, LOST, TRACKED, TrackerConfig
from flocking_core.world.layout import with_robot_count
from overhead_tracker.annotate import annotate
from overhead_tracker.diagnostics import ERROR, OK, WARN, TrackerStats
from overhead_tracker.pipeline import (
    PARK_X,
    FrameResult,
    TrackingPipeline,
    check_frame,
    initial_order,
    sensing_poses,
)

POSES = np.array([[1.0, 1.0, 0.0], [2.0, 1.5, 1.0], [3.0, 0.5, -2.0]])
IMAGE = np.zeros((20, 30, 3), dtype=np.uint8)


class StandIn:
    """A detector that returns whatever the test puts in ``detections`` (world (m, 3)), ignoring the image."""

    def __init__(self) -> None:
        self.detections = POSES.copy()

    def __call__(self, image: np.ndarray) -> tuple[np.ndarray, None]:
        return self.detections, None


def test_frames_are_refused_until_initialised_and_when_malformed() -> None:
    detector = StandIn()
    pipe = TrackingPipeline(3, detector, TrackerConfig(coast_s=0.2), width=30, height=20)
    first = pipe.process(IMAGE, 0.0)
    assert "not initialised" in first.error and not first.sensed.any()
    pipe.reset(POSES, 0.0)
    for bad, why in [(IMAGE.astype(np.float32), "8-bit"), (IMAGE[:, :, :2], "shape"), (IMAGE[:10], "calibration"),
                     ("frame", "8-bit")]:
        result = pipe.process(bad, 0.1)
        assert why in result.error and not result.sensed.any()
    ok = pipe.process(IMAGE[:, :, 0], 0.1)  # mono8 is fine
    assert ok.error == "" and ok.sensed.all() and np.allclose(ok.poses, POSES, atol=1e-9)
    with pytest.raises(ValueError, match="finite"):
        pipe.reset(np.full((3, 3), np.nan), 0.0)


def test_only_tracked_robots_get_sensing_and_lost_ones_are_parked() -> None:
    detector = StandIn()
    pipe = TrackingPipeline(3, detector, TrackerConfig(coast_s=0.2))
    pipe.reset(POSES, 0.0)
    detector.detections = POSES[[0, 2]]  # robot 1 is not seen
    coasting = pipe.process(IMAGE, 0.1)
    assert coasting.state.tolist() == [TRACKED, COASTING, TRACKED]
    assert coasting.sensed.tolist() == [True, False, True]
    assert np.allclose(sensing_poses(coasting)[1], POSES[1], atol=1e-6)  # still seen by the others
    lost = pipe.process(IMAGE, 0.5)
    assert lost.state.tolist() == [TRACKED, LOST, TRACKED] and np.isnan(lost.poses[1]).all()
    parked = sensing_poses(lost)
    assert parked[1, 0] <= PARK_X and np.allclose(parked[[0, 2]], POSES[[0, 2]], atol=1e-6)
    detector.detections = np.zeros((0, 3))  # a black frame: nothing seen, nobody gets sensing
    assert not pipe.process(IMAGE, 0.6).sensed.any()
    assert "earlier" in pipe.process(IMAGE, 0.3).error  # an out-of-order frame is refused
    pipe.reset(POSES, 1.0)
    start = pipe.process(IMAGE, 1.0)  # nothing seen in the start frame: no sensing from the start poses
    assert start.state.tolist() == [COASTING] * 3 and not start.sensed.any()


def test_initial_order_rules() -> None:
    shuffled = POSES[[2, 0, 1]]
    assert np.array_equal(initial_order(shuffled, None, 3).poses, POSES)  # identical markers: numbered by x
    by_id = initial_order(shuffled, np.array([1, 2, 0]), 3)
    assert np.array_equal(by_id.poses, POSES[[1, 2, 0]]) and by_id.missing == () and by_id.ignored_ids == ()
    no_heading = shuffled.copy()
    no_heading[:, 2] = np.nan
    assert np.isnan(initial_order(no_heading, None, 3).poses[:, 2]).all()  # not made up: the tracker learns it
    with pytest.raises(ValueError, match="exactly 3"):
        initial_order(POSES[:2], None, 3)
    close = POSES.copy()
    close[1, 0] = close[0, 0] + 0.01  # two robots side by side across x: which is which?
    with pytest.raises(ValueError, match=r"less than 0.05 m apart in x"):
        initial_order(close, None, 3)
    with pytest.raises(ValueError, match="more than once"):
        initial_order(POSES, np.array([0, 0, 1]), 3)
    with pytest.raises(ValueError, match="no marker of robots 0..2"):
        initial_order(POSES, np.array([7, 12, 30]), 3)
    with pytest.raises(ValueError, match="8-bit"):
        check_frame(None)


def test_aruco_ids_outside_the_robots_are_ignored_and_unseen_robots_start_lost() -> None:
    target = np.array([[4.0, 4.0, 0.0], [4.5, 4.0, 0.0]])  # a calibration target's tags, ids 20 and 21
    start = initial_order(np.vstack([POSES[[0, 2]], target]), np.array([0, 2, 20, 21]), 3)
    assert start.ignored_ids == (20, 21) and start.missing == (1,) and np.isnan(start.poses[1]).all()
    text = start.describe()
    assert "robot 1: not in view" in text and "20, 21" in text and "robot 2: x 3.000 m" in text


class IdStandIn:
    """An ArUco-like detector: the test's world detections and their ids."""

    def __init__(self, detections: np.ndarray, ids: np.ndarray) -> None:
        self.detections, self.ids = detections, ids

    def __call__(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.detections, self.ids


def test_aruco_mode_initialises_itself_from_the_ids() -> None:
    detector = IdStandIn(np.vstack([POSES[[0, 2]], [[4.0, 4.0, 0.0]]]), np.array([0, 2, 40]))
    pipe = TrackingPipeline(3, detector, TrackerConfig())
    first = pipe.process(IMAGE, 0.0)  # no reset, no start poses: the ids say who is who
    assert first.error == "" and pipe.initialised and pipe.initialisation is not None
    assert first.state.tolist() == [TRACKED, LOST, TRACKED] and first.extra == 1  # id 40 ignored
    assert np.allclose(first.poses[[0, 2]], POSES[[0, 2]])
    detector.detections, detector.ids = POSES.copy(), np.array([0, 1, 2])  # robot 1 comes into view
    later = pipe.process(IMAGE, 0.1)
    assert later.state.tolist() == [TRACKED] * 3 and np.allclose(later.poses, POSES) and pipe.initialisation is None
    nothing = TrackingPipeline(3, IdStandIn(np.zeros((1, 3)), np.array([9])), TrackerConfig()).process(IMAGE, 0.0)
    assert "no marker of robots 0..2" in nothing.error and not nothing.sensed.any()


@pytest.mark.parametrize("mode", ["position", "aruco"])
def test_rendered_frame_round_trip(mode: str) -> None:
    robot = load_robot("moorebot")
    world = with_robot_count("obs1", 5)
    camera = CameraModel.default(world.arena_side)
    cal = Calibration.from_camera(camera)
    truth = np.column_stack([1.0 + 0.6 * np.arange(5), [1.0, 1.8, 1.2, 2.0, 1.4], [0.0, 1.0, -2.0, 2.5, -0.5]])
    frame = Renderer(world, robot, camera, RenderConfig(marker_mode=mode, seed=1)).render(truth[::-1], frame=0)
    assert frame is not None
    pipe = TrackingPipeline(5, make_detector(mode, cal), width=cal.width, height=cal.height)
    start = pipe.reset_from_detections(frame, 0.0)  # robots by x (position) or by id (aruco: rendered reversed)
    order = np.arange(5) if mode == "position" else np.arange(5)[::-1]
    assert np.abs(start.poses[:, :2] - truth[order, :2]).max() < 0.01
    result = pipe.process(frame, 1 / 30)
    assert result.sensed.all() and np.abs(result.poses[:, :2] - truth[order, :2]).max() < 0.01
    drawn = annotate(frame, cal, result.poses, np.array([TRACKED, COASTING, LOST, TRACKED, TRACKED]))
    assert drawn.shape == frame.shape and not np.array_equal(drawn, frame)
    with pytest.raises(ValueError, match="marker_mode"):
        make_detector("stripes", cal)


def test_statistics_levels() -> None:
    stats = TrackerStats(camera_timeout=1.0)
    assert stats.status(0.0)[0] == ERROR  # no frame yet
    state = np.array([TRACKED, TRACKED])
    for k in range(31):
        stats.frame(k / 30, "", state, 2, 0)
        stats.latency(0.01)
    level, message, values = stats.status(1.0)
    assert level == OK and values["fps"] == "30.0" and values["latency_p99_ms"] == "10.0"
    stats.frame(1.01, "", np.array([TRACKED, LOST]), 1, 1)
    assert stats.status(1.02)[0] == WARN and stats.status(1.02)[2]["lost_tracks"] == "1"
    stats.frame(1.05, "image encoding '16UC1' is not supported")
    level, message, values = stats.status(1.06)
    assert level == ERROR and "16UC1" in message and values["refused_frames"] == "1"
    assert "camera stopped" in stats.status(5.0)[1]
    assert FrameResult(0.0, POSES, state, state == TRACKED, 0, 0).error == ""
