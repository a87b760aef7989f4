"""Start poses: random non-overlapping robots in an area, for any swarm size (numba, world frame, m).

Draws come from the counter-based generator (stream ``STREAM_START``): positions use counters
0, 2, 4, ... (x, y pairs) below ``START_HEADING_COUNTER``, headings ``START_HEADING_COUNTER + i``.
Random sequential placement jams near 54.7 % of the plane covered (Feder 1980); an area asked for
more robots than that is refused at once with the count that fits (``start_capacity``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flocking_core.rng import STREAM_START, uniform
from flocking_core.world.cells import bucket, cell_coord, cells_insert, new_cells

START_CLEARANCE = 0.02  # m: minimum gap between robots at the start
START_HEADING_COUNTER = 1_000_000_000  # start headings draw from here on; positions below it
JAMMING_COVERAGE = 0.547  # random sequential placement jams at this cover (discs of radius + clearance / 2)


@njit(cache=True, error_model="numpy")
def sample_start_poses(seed: int, area: np.ndarray, n: int, radius: float, clearance: float,
                       px: np.ndarray, py: np.ndarray, heading: np.ndarray) -> bool:
    """Random non-overlapping positions and random headings inside ``area`` (x0, y0, x1, y1).

    Deterministic in ``seed``: each robot takes the first of up to 10,000 uniform draws that keeps
    ``clearance`` (m) from the robots placed before it, found through a cell list (O(n) for the
    whole swarm). Returns False if a robot finds no place.
    """
    width = area[2] - area[0] - 2.0 * radius
    height = area[3] - area[1] - 2.0 * radius
    min_d2 = (2.0 * radius + clearance) ** 2
    h = 2.0 * radius + clearance
    head, links = new_cells(n)
    counter = 0
    for i in range(n):
        placed = False
        for _ in range(10000):
            if counter >= START_HEADING_COUNTER:
                return False
            x = area[0] + radius + uniform(seed, STREAM_START, counter) * width
            y = area[1] + radius + uniform(seed, STREAM_START, counter + 1) * height
            counter += 2
            if not _crowded(x, y, min_d2, h, px, py, head, links):
                px[i] = x
                py[i] = y
                cells_insert(i, x, y, h, head, links)
                placed = True
                break
        if not placed:
            return False
        heading[i] = math.pi - 2.0 * math.pi * uniform(seed, STREAM_START, START_HEADING_COUNTER + i)
    return True


@njit(cache=True, error_model="numpy")
def _crowded(x: float, y: float, min_d2: float, h: float, px: np.ndarray, py: np.ndarray, head: np.ndarray,
             links: np.ndarray) -> bool:
    """Tell whether a robot of the grid (cells of side h = sqrt(min_d2) m) lies nearer than sqrt(min_d2) to (x, y)."""
    col = cell_coord(x, h)
    row = cell_coord(y, h)
    side = int(math.sqrt(head.shape[0]) + 0.5)
    for dc in range(-1, 2):
        for dr in range(-1, 2):
            j = head[bucket(col + dc, row + dr, side)]
            while j >= 0:
                if (x - px[j]) ** 2 + (y - py[j]) ** 2 < min_d2:
                    return True
                j = links[j]
    return False


def start_capacity(area: np.ndarray, radius: float, clearance: float = START_CLEARANCE) -> int:
    """Return the most robots of ``radius`` (m) random placement can be asked to fit in ``area`` (x0, y0, x1, y1)."""
    width = max(area[2] - area[0] - 2.0 * radius, 0.0) + 2.0 * radius + clearance
    height = max(area[3] - area[1] - 2.0 * radius, 0.0) + 2.0 * radius + clearance
    disc = math.pi * (radius + 0.5 * clearance) ** 2
    return max(1, int(JAMMING_COVERAGE * width * height / disc))


def start_poses(world, robot, seed: int, clearance: float = START_CLEARANCE, area: str = "start") -> np.ndarray:
    """Random non-overlapping start poses (n, 3) = (x, y, heading) inside A; deterministic in seed.

    ``area`` "goal" samples them in B instead (where robots stand after a trial).
    """
    n = world.robots
    px = np.zeros(n)
    py = np.zeros(n)
    heading = np.zeros(n)
    bounds = world.area_array(area)
    check_fit(n, bounds, robot.radius, clearance, f"world '{world.name}'", area)
    if not sample_start_poses(int(seed), bounds, n, robot.radius, clearance, px, py, heading):
        raise ValueError(f"the {n} robots of world '{world.name}' do not fit in its {area} area "
                         f"(no free place found in 10,000 random draws for one of them)")
    return np.stack([px, py, heading], axis=1)


def check_fit(n: int, area: np.ndarray, radius: float, clearance: float, what: str, name: str = "start",
              error: type[Exception] = ValueError) -> None:
    """Raise ``error``, saying how many fit, if ``n`` robots cannot be placed at random in ``area``."""
    capacity = start_capacity(area, radius, clearance)
    if n > capacity:
        size = f"{area[2] - area[0]:g} m x {area[3] - area[1]:g} m"
        raise error(f"{n} robots of radius {radius:g} m do not fit in the {size} {name} area of {what}: random "
                         f"placement fits about {capacity} (at most {JAMMING_COVERAGE:.1%} of it covered); "
                         f"enlarge the area or use fewer robots")
