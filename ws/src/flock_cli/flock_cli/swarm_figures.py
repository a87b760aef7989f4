"""Pictures of big swarms: one trial of a world as snapshots, and robot-steps/s against swarm size.

    python -m flock_cli.swarm_figures trial --world swarm1000 --seed 1 --out docs/images/swarm1000.png
    python -m flock_cli.swarm_figures scale --json scale.json --out docs/images/scale.png

``scale`` reads the JSON line that ``flock bench scale`` prints last.
"""
from __future__ import annotations

import argparse
import json
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from flocking_core.world.plot import draw_world  # noqa: E402

SNAPSHOTS = 5  # robot positions drawn at this many evenly spaced times


def trial_picture(world_name: str, seed: int, theta: float, path: str) -> dict[str, float]:
    """Run one recorded trial of ``world_name`` and save snapshots of it as a PNG; returns its figures."""
    from flocking_core.ld.params import LDParams
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec

    engine = BatchEngine(world_name, threads=1)
    begin = time.perf_counter()
    result = engine.run([TrialSpec(params=LDParams.default(), theta=theta, seed=seed, record=True)])[0]
    wall = time.perf_counter() - begin
    assert result.trajectory is not None
    poses = result.trajectory.poses
    fig, ax = plt.subplots(figsize=(8, 8))
    draw_world(ax, engine.world)
    colours = plt.cm.viridis(np.linspace(0.0, 1.0, SNAPSHOTS))
    steps = np.linspace(0, len(poses) - 1, SNAPSHOTS).round().astype(int)
    for colour, step in zip(colours, steps):
        ax.scatter(poses[step, :, 0], poses[step, :, 1], s=1.5, color=colour, label=f"t = {step * engine.dt:.0f} s")
    failed = ~np.isnan(result.failed_at)
    ax.scatter(poses[-1, failed, 0], poses[-1, failed, 1], s=12, marker="x", color="red", label="failed robot")
    ax.legend(loc="upper left", fontsize=8, markerscale=4)
    entered = int((~np.isnan(result.entered_at)).sum())
    ax.set_title(f"{engine.world.name}: {engine.world.robots} robots, seed {seed}, theta {theta}: "
                 f"T = {result.T:.0f} s, {entered} in B, {result.failures} failed, C = {result.C:.2f}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"T": result.T, "D": result.D, "I": result.I, "C": result.C, "entered": entered,
            "failures": result.failures, "completed": result.completed, "wall_s": wall}


def scale_picture(figures: dict, path: str) -> None:
    """Save robot-steps/s (and real-time factor) against swarm size from ``flock bench scale``'s JSON."""
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for cells, style, label in ((True, "o-", "cell lists"), (False, "s--", "direct (n x n) loops")):
        rows = sorted((r for r in figures["sizes"] if r["cells"] == cells), key=lambda r: r["robots"])
        if rows:
            ax.plot([r["robots"] for r in rows], [r["robot_steps_per_s"] / 1e6 for r in rows], style, label=label)
    ax.set_xscale("log")
    ax.set_xlabel("robots in the trial (constant density)")
    ax.set_ylabel("M robot-steps/s (one thread)")
    ax.set_ylim(bottom=0)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax.set_title(f"flock bench scale: {figures['timeout_s']:.0f} s trials, spread_pairs {figures['spread_pairs']}, "
                 f"medians of {figures['repeats']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    """Parse the command line and draw the picture asked for."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    trial = sub.add_parser("trial")
    trial.add_argument("--world", default="swarm1000")
    trial.add_argument("--seed", type=int, default=1)
    trial.add_argument("--theta", type=float, default=0.0)
    trial.add_argument("--out", required=True)
    scale = sub.add_parser("scale")
    scale.add_argument("--json", required=True, help="a file holding the last line of flock bench scale")
    scale.add_argument("--out", required=True)
    args = parser.parse_args()
    if args.what == "trial":
        print(json.dumps(trial_picture(args.world, args.seed, args.theta, args.out)))
    else:
        with open(args.json, encoding="utf-8") as handle:
            scale_picture(json.loads(handle.read().strip().splitlines()[-1]), args.out)


if __name__ == "__main__":
    main()
