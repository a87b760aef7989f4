"""The simulated lab end to end: renderer -> camera frames -> tracker -> LD nodes -> physics, in lockstep.

A graph with ``sensing`` = ``tracker`` (``flock_bringup.graph``): the synthetic overhead camera renders
every cycle's 1080p frame of the simulator's poses, the tracker finds the position-only markers,
gives every robot its sensing on the trial manager's go and publishes the poses the trial manager
scores from. Checked: the trial is scored from the tracker's poses (pose source, frames, no ID
switches) and agrees with the score from ground truth; a camera that stops aborts the trial with the
reason and the next trial runs; a tracker restarted mid-trial is reported in the result; a robot the
tracker loses (an occluder over it) is failed and reported; a real WebSocket client of the live
view's Foxglove server gets the robots' scene and the annotated camera image during a trial. Every
wait is bounded; DDS stays on this host (ros_env_factory, offsets 30-31).
"""
from __future__ import annotations

import json
import os
import struct
import threading
import time
from typing import Any, Iterator

import pytest

from flocking_core.world.geometry import start_poses
from flocking_core.world.layout import load_robot, with_robot_count

ROBOTS = 4
WORLD = "obs1"
FOXGLOVE_PORT = 21000 + os.getpid() % 1000


def _graph(extra_camera: dict[str, Any] | None = None) -> Any:
    from flock_bringup.graph import Graph, GraphConfig

    config = GraphConfig(world=WORLD, robots=ROBOTS, sensing="tracker", camera=extra_camera or {},
                         extra_manager={"sim_timeout": 6.0, "lost_timeout": 0.5},
                         foxglove_port=-1 if extra_camera else FOXGLOVE_PORT)
    return Graph(config)


@pytest.fixture(scope="module")
def lab(ros_env_factory: Any) -> Iterator[tuple[Any, Any]]:
    from trial_manager.client import TrialClient

    with ros_env_factory(30), _graph() as graph, TrialClient(timeout=30.0, lost_after=10.0) as client:
        client.wait_ready(ROBOTS, timeout=90.0)
        yield graph, client


def test_trial_is_scored_from_the_tracked_poses(lab: tuple[Any, Any]) -> None:
    _, client = lab
    outcome = client.run_trial(world=WORLD, theta=0.0, seed=3, timeout=6.0)
    assert outcome.pose_source == "overhead_tracker"
    assert outcome.T == pytest.approx(6.0)
    tracking = outcome.tracking
    assert tracking is not None and tracking["frames"] >= 55 and tracking["frames_without_truth"] == 0
    assert tracking["id_switches"] == 0 and tracking["tracks_lost"] == 0
    assert tracking["position_rmse_mm"] < 10.0
    assert outcome.true_C == pytest.approx(outcome.C, rel=0.02)
    assert outcome.D == pytest.approx(outcome.true_D, abs=0.05)
    assert outcome.reposition == {"mode": "teleport"}
    assert all(r["failure_cause"] == "" for r in outcome.robots)


def test_the_live_view_serves_a_foxglove_client_during_a_trial(lab: tuple[Any, Any]) -> None:
    from websockets.sync.client import connect
    from websockets.typing import Subprotocol

    _, client = lab
    channels: dict[str, int] = {}
    got: dict[int, int] = {}  # subscription id -> binary messages received
    wanted = {"/lab/robots": 1, "/lab/camera": 2}
    url = f"ws://127.0.0.1:{FOXGLOVE_PORT}"
    with connect(url, subprotocols=[Subprotocol("foxglove.sdk.v1")], open_timeout=10.0) as ws:
        deadline = time.monotonic() + 60.0
        while set(wanted) - set(channels) and time.monotonic() < deadline:
            message = ws.recv(timeout=1.0)
            if isinstance(message, str) and json.loads(message).get("op") == "advertise":
                channels.update({c["topic"]: c["id"] for c in json.loads(message)["channels"]})
        assert set(wanted) <= set(channels), channels
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": sub, "channelId": channels[topic]} for topic, sub in wanted.items()]}))
        trial = threading.Thread(target=client.run_trial, kwargs={"world": WORLD, "seed": 8, "timeout": 3.0})
        trial.start()
        deadline = time.monotonic() + 60.0
        while (len(got) < len(wanted) or min(got.values()) < 3) and time.monotonic() < deadline:
            try:
                message = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            if isinstance(message, bytes) and message[0] == 1:  # message data: opcode, subscription id, time
                sub = struct.unpack_from("<I", message, 1)[0]
                got[sub] = got.get(sub, 0) + 1
        trial.join(timeout=60.0)
    assert got.get(1, 0) >= 3 and got.get(2, 0) >= 3, got


def _once_under_way(action: Any, sim_time: float = 1.0) -> Any:
    """Return a trial feedback callback that runs ``action`` once, at the first feedback ``sim_time`` s in."""
    done = threading.Event()

    def feedback(msg: Any) -> None:
        if msg.sim_time >= sim_time and not done.is_set():
            done.set()
            action()

    return feedback


def test_a_camera_that_stops_aborts_the_trial_and_the_next_one_runs(lab: tuple[Any, Any]) -> None:
    from trial_manager.client import TrialRejected

    graph, client = lab
    stop = _once_under_way(lambda: graph.kill("overhead_camera", restart=False))
    with pytest.raises(TrialRejected, match="no poses on /robot_poses for 6 s"):  # the watchdog, not the timeout
        client.run_trial(world=WORLD, theta=0.0, seed=4, timeout=60.0, feedback=stop, wall_timeout=300.0)
    graph.resume("overhead_camera")
    outcome = client.run_trial(world=WORLD, theta=0.0, seed=5, timeout=3.0)
    assert outcome.T == pytest.approx(3.0) and outcome.pose_source == "overhead_tracker"


def test_a_tracker_restarted_mid_trial_is_reported(lab: tuple[Any, Any]) -> None:
    graph, client = lab
    restart = _once_under_way(lambda: graph.kill("overhead_tracker", restart=True))
    outcome = client.run_trial(world=WORLD, theta=0.0, seed=6, timeout=8.0, wall_timeout=300.0, feedback=restart)
    assert "the pose source was silent for" in outcome.message
    assert "publisher restarted during the trial" in outcome.message
    assert outcome.T == pytest.approx(8.0)


def test_a_robot_the_tracker_loses_is_failed_and_reported(ros_env_factory: Any) -> None:
    from trial_manager.client import TrialClient

    seed = 7
    world = with_robot_count(WORLD, ROBOTS)
    x, y, _ = start_poses(world, load_robot("moorebot"), seed)[0]
    occluder = [float(x) - 0.3, float(y) - 0.3, float(x) + 0.3, float(y) + 0.3, 0.0, 1000.0]
    with ros_env_factory(31), _graph({"occlusion": occluder}) as _, TrialClient(timeout=30.0) as client:
        client.wait_ready(ROBOTS, timeout=90.0)
        outcome = client.run_trial(world=WORLD, theta=0.0, seed=seed, timeout=4.0, wall_timeout=120.0)
    # The occluder hangs above the floor: seen in perspective it hides whoever passes under its image.
    lost = [r for r in outcome.robots if r["failed"] and r["failure_cause"] in ("lost", "watchdog")]
    assert lost, outcome.robots
    assert outcome.tracking is not None and outcome.tracking["tracks_lost"] >= 1
    assert outcome.failures == len(lost)
