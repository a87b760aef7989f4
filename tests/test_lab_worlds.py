"""The simulated lab (renderer -> camera -> tracker -> LD nodes -> physics, lockstep) on worlds we do not ship.

Worlds of this test's own (``tests/fixtures``): twelve robots in an 8 m arena with A top left, B bottom
right and a wall with a gap between them; thirty robots in a 9 m arena behind a wall with two gaps (packed
so tight at the start that neighbouring markers touch in the image). A trial that can run is scored from
the tracked poses; one that cannot start (no robot ever gets sensing: here a tracker whose detector is set
to need more contrast than the markers have) is aborted with the reason, never run to its timeout as a
trial of stopped robots.
DDS stays on this host (ros_env_factory, offsets 65-67); every wait is bounded.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

FIXTURES = Path(__file__).parent / "fixtures"


def _lab(world: str, robots: int, record: str = "", sim_timeout: float = 10.0,
         tracker: dict[str, Any] | None = None) -> Any:
    from flock_bringup.graph import GraphConfig

    return GraphConfig(world=world, robots=robots, sensing="tracker", record_dir=record,
                       extra_manager={"sim_timeout": sim_timeout}, tracker=tracker or {})


@pytest.mark.parametrize(("world", "robots", "offset"), [("gap12.yaml", 12, 65), ("wall30_9m.yaml", 30, 66)])
def test_a_trial_on_our_own_world_is_scored_from_the_tracked_poses(world: str, robots: int, offset: int,
                                                                    ros_env_factory: Any) -> None:
    from flock_bringup.graph import Graph
    from trial_manager.client import TrialClient

    path = str(FIXTURES / world)
    with ros_env_factory(offset), Graph(_lab(path, robots)), TrialClient(timeout=30.0) as client:
        client.wait_ready(robots, timeout=120.0)
        outcome = client.run_trial(world=path, theta=0.0, seed=3, timeout=4.0, wall_timeout=300.0)
    assert outcome.pose_source == "overhead_tracker" and outcome.T == pytest.approx(4.0)
    assert outcome.failures == 0 and not any(r["failed"] for r in outcome.robots), outcome.message
    tracking = outcome.tracking
    assert tracking is not None and tracking["frames"] >= 35 and tracking["id_switches"] == 0
    assert tracking["position_rmse_mm"] < 10.0
    assert outcome.true_C == pytest.approx(outcome.C, rel=0.02)


def test_a_lab_trial_whose_robots_get_no_sensing_is_aborted_with_the_reason(ros_env_factory: Any,
                                                                           tmp_path: Path) -> None:
    from flock_bringup.graph import Graph
    from trial_manager.client import TrialClient, TrialRejected

    path = str(FIXTURES / "gap12.yaml")
    blind = {"detector.min_contrast": 255.0}  # the markers are 195 grey levels above the floor: never found
    with ros_env_factory(67), Graph(_lab(path, 12, str(tmp_path), sim_timeout=4.0, tracker=blind)), \
            TrialClient(timeout=30.0) as client:
        client.wait_ready(12, timeout=120.0)
        with pytest.raises(TrialRejected) as caught:
            client.run_trial(world=path, theta=0.0, seed=3, timeout=600.0, wall_timeout=300.0)
    reason = str(caught.value)
    assert "(cycle 0)" in reason and "have no sensing" in reason, reason
    line = json.loads((tmp_path / "results.jsonl").read_text().splitlines()[-1])
    assert line["status"] == "aborted" and line["message"] in reason
