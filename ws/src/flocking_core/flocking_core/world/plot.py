"""Draw a trial: arena, areas A and B, obstacles, each robot's path, failures and the result."""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon, Rectangle  # noqa: E402

from .geometry import segments_to_boxes  # noqa: E402
from .layout import World  # noqa: E402


def draw_world(ax: plt.Axes, world: World) -> None:
    """Arena walls, A, B, cylinders and barrier boxes, in the world frame (m)."""
    side = world.arena_side
    ax.add_patch(Rectangle((0, 0), side, side, fill=False, lw=2, color="black"))
    for area, colour, label in ((world.start_area, "tab:blue", "A"), (world.goal_area, "tab:green", "B")):
        x0, y0, x1, y1 = area
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=colour, alpha=0.15))
        ax.text(0.5 * (x0 + x1), 0.5 * (y0 + y1), label, ha="center", va="center", fontsize=16, color=colour, alpha=0.7)
    for x, y, r in world.cylinders:
        ax.add_patch(Circle((x, y), r, color="dimgray"))
    for cx, cy, ux, uy, half_len, half_thick in segments_to_boxes(world.segments):
        corners = [(cx + a * ux - b * uy, cy + a * uy + b * ux)
                   for a, b in ((-half_len, -half_thick), (half_len, -half_thick), (half_len, half_thick),
                                (-half_len, half_thick))]
        ax.add_patch(Polygon(corners, color="saddlebrown"))
    ax.set_xlim(-0.1, side + 0.1)
    ax.set_ylim(-0.1, side + 0.1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def plot_trial(world: World, poses: np.ndarray, time: np.ndarray, failed_at: np.ndarray, entered_at: np.ndarray,
               robot_radius: float, title: str, path: str) -> None:
    """Save a PNG of one trial. poses: (steps, n, 3) world-frame (x, y, heading); times in s."""
    fig, ax = plt.subplots(figsize=(7, 7))
    draw_world(ax, world)
    n = poses.shape[1]
    colours = plt.cm.tab10(np.linspace(0, 1, max(n, 2)))
    dt = time[1] - time[0] if len(time) > 1 else 1.0
    for i in range(n):
        end = len(time) if math.isnan(failed_at[i]) else int(round(failed_at[i] / dt)) + 1
        ax.plot(poses[:end, i, 0], poses[:end, i, 1], color=colours[i % len(colours)], lw=1.0, alpha=0.85)
        ax.add_patch(Circle((poses[0, i, 0], poses[0, i, 1]), robot_radius, fill=False,
                            color=colours[i % len(colours)], lw=1))
        final = poses[-1, i]
        if not math.isnan(failed_at[i]):
            ax.plot(final[0], final[1], marker="x", color="red", ms=11, mew=2.5)
        else:
            ax.add_patch(Circle((final[0], final[1]), robot_radius, color=colours[i % len(colours)], alpha=0.8))
            ax.plot([final[0], final[0] + 1.5 * robot_radius * math.cos(final[2])],
                    [final[1], final[1] + 1.5 * robot_radius * math.sin(final[2])], color="black", lw=1)
    ax.plot([], [], marker="x", color="red", ls="", ms=9, mew=2, label="failed robot")
    ax.legend(loc="upper left", fontsize=9)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
