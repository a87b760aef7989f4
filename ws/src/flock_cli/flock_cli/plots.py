"""Pictures of one trial: the title every ``--plot`` uses, and a graph trial drawn from its MCAP bag."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from flocking_core.trial.spec import TrialResult
    from trial_manager.client import TrialOutcome


def trial_title(label: str, theta: float, seed: int, result: TrialResult | TrialOutcome) -> str:
    """Return a two-line picture title: where the trial ran, its failure rate and seed, its T (s), D, I (m), C."""
    return (f"{label}, theta={theta}, seed={seed}: "
            f"{'completed' if result.completed else 'timed out'} at T={result.T:.1f} s\n"
            f"D={result.D:.2f} m, I={result.I:.2f} m, C={result.C:.3f}, {result.failures} failed")


def read_bag_poses(bag: str) -> tuple[np.ndarray, np.ndarray]:
    """Read the poses (steps, n, 3) world-frame (x, y, heading) and times (steps,) in s from a bag's /sim/poses."""
    import numpy as np
    from rosbags.highlevel import AnyReader

    from flocking_ros.adapter import poses_from_pose_array

    frames, stamps = [], []
    with AnyReader([Path(bag)]) as reader:
        connections = [c for c in reader.connections if c.topic == "/sim/poses"]
        for connection, _, raw in reader.messages(connections=connections):
            msg: Any = reader.deserialize(raw, connection.msgtype)
            stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
            frames.append(poses_from_pose_array(msg))
    order = np.argsort(stamps, kind="stable")
    times = np.asarray(stamps)[order]
    return np.asarray(frames)[order], times - times[0]


def plot_bag_trial(outcome: TrialOutcome, world_name: str, robots: int, title: str, path: str) -> None:
    """Save a PNG of a graph trial of ``robots`` robots in ``world_name`` from the poses in its bag."""
    from flocking_core.ld.robot import load_robot
    from flocking_core.world.layout import with_robot_count
    from flocking_core.world.plot import plot_trial

    poses, times = read_bag_poses(outcome.bag_path)
    plot_trial(with_robot_count(world_name, robots), poses, times, outcome.failed_at, outcome.entered_at,
               load_robot().radius, title, path)
