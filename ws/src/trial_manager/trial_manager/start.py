"""Getting the robots to a trial's start poses: teleported by the simulator, or driven there.

``teleport`` calls the simulator's ``/swarm_sim/reposition`` (the simulator-only fast path; the
trial starts with the first frame stamped at or after the placed poses' stamp); ``drive``
(``trial_manager.drive``) drives every robot from the tracked poses to the start poses of the trial's
seed (``flocking_core.world.geometry.start_poses``) and the trial starts with the next frame.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from flocking_core.trial.spec import TrialSpec
from flocking_core.world.geometry import start_poses
from flocking_core.world.layout import World, load_robot
from flocking_interfaces.srv import Reposition
from flocking_ros.adapter import poses_from_pose_array, stamp_ns

from .errors import TrialError

REPOSITION_MODES = ("teleport", "drive")


def make_driver(node: Any, robots: int) -> Any:
    """Return the ``DriveToStart`` of a manager whose ``reposition`` parameter is drive, else None."""
    mode = str(node.get_parameter("reposition").value)
    if mode not in REPOSITION_MODES:
        raise ValueError(f"reposition must be one of {', '.join(REPOSITION_MODES)}, got '{mode}'")
    if mode != "drive":
        return None
    from .drive import DriveToStart  # the planner is loaded only when it is used

    return DriveToStart(node, node.wait, node.cycles, load_robot(node.get_parameter("robot_model").value), robots)


async def teleport(node: Any, spec: TrialSpec, world: World, name: str) -> tuple[int, np.ndarray]:
    """Have the simulator place the robots at the trial's start poses; return their stamp (ns) and them (n, 3)."""
    if not await node.wait.service_ready(node.sim_reposition):
        raise TrialError("the simulator's /swarm_sim/reposition service is not available")
    try:
        request = Reposition.Request(seed=int(spec.seed), world=name, trial=node.announcer.trial)
        answer = (await node.wait.call([node.sim_reposition], request, timeout=10.0))[0]
    except TimeoutError as error:
        raise TrialError(f"the simulator does not answer: {error}") from None
    if not answer.success:
        raise TrialError(f"reposition failed: {answer.message}")
    poses = poses_from_pose_array(answer.poses)
    if poses.shape[0] != world.robots:
        raise TrialError(f"the simulator has {poses.shape[0]} robots, the trial needs {world.robots}")
    return stamp_ns(answer.poses.header.stamp), poses


async def to_start(node: Any, spec: TrialSpec, world: World,
                   name: str) -> tuple[int, np.ndarray | None, dict[str, Any]]:
    """Get the robots of ``node`` (the trial manager) to the start poses.

    Returns the trial's first stamp (ns), the poses the robots were placed at (teleport; None when
    driven) and how they got there.
    """
    if node.driver is None:
        stamp, placed = await teleport(node, spec, world, name)
        return stamp, placed, {"mode": "teleport"}
    from flocking_core.lab.reposition import RepositionConfig

    targets = start_poses(world, node.driver.robot, int(spec.seed))
    config = RepositionConfig(timeout_s=float(node.get_parameter("reposition_timeout").value),
                              latency_s=float(node.get_parameter("reposition_latency").value))
    report = await node.driver.run(world, targets, config)
    return node.driver.last_stamp + 1, None, report
