"""Cell lists: the same neighbours in the same order, the same IR readings, contacts, spread and trials."""
import math
from dataclasses import replace

import numpy as np
import pytest

from flocking_core.ld.params import LDParams
from flocking_core.trial.engine import BatchEngine
from flocking_core.trial.kernel import ROBOT_BLOCK_ROBOTS
from flocking_core.trial.spec import SpecError, TrialSpec
from flocking_core.trial.task import failure_counter, mean_working_distance, spread_of_points
from flocking_core.world.cell_contacts import resolve_contacts_cells
from flocking_core.world.cell_sensing import cast_ir_cells, sense_neighbours_cells
from flocking_core.world.cells import new_sorted_cells, sort_cells
from flocking_core.world.geometry import build_proximity_grid, resolve_contacts, segments_to_boxes
from flocking_core.world.layout import load_robot, load_world, world_from_dict
from flocking_core.world.sensing import cast_ir, noise_counter, pairwise_d2, sense_neighbours
from flocking_core.world.start import sample_start_poses, start_poses

ROBOT = load_robot()
OBS2 = load_world("obs2")
BOXES = segments_to_boxes(OBS2.segments)


def lattice_and_random(seed, n, spacing, side=6.7):
    """Robots on a lattice of cell-border points (ties in range) plus random ones, clipped into the arena."""
    rng = np.random.default_rng(seed)
    k = int(math.sqrt(n // 2)) + 1
    grid = np.array([(0.2 + spacing * a, 0.2 + spacing * b) for a in range(k) for b in range(k)])[: n // 2]
    rest = rng.uniform(0.13, side - 0.13, size=(n - len(grid), 2))
    points = np.concatenate([grid, rest])
    return points[:, 0].copy(), points[:, 1].copy(), rng.uniform(-math.pi, math.pi, n)


@pytest.mark.parametrize("seed, n, sensor_range, limit, side", [(0, 40, 2.0, 4, 6.7), (1, 120, 0.5, 9, 6.7),
                                                                (2, 200, 3.0, 200, 6.7), (3, 60, 1.0, 0, 6.7),
                                                                (5, 600, 2.0, 4, 5.0), (7, 300, 1.0, 6, 3.0)])
def test_neighbours_are_the_same_in_the_same_order(seed, n, sensor_range, limit, side):
    """Sparse and dense swarms (the last two: the outer ring of the 5 x 5 cells mostly skipped)."""
    px, py, heading = lattice_and_random(seed, n, sensor_range, side)  # lattice points lie on cell borders
    cos_h, sin_h = np.cos(heading), np.sin(heading)
    d2 = np.empty((n, n))
    pairwise_d2(px, py, d2)
    start, coords, key = new_sorted_cells(n)
    h = sensor_range / (2 if seed % 2 else 1)  # cells of the range (3 x 3 scanned) or of half of it (5 x 5)
    sort_cells(px, py, h, start, coords, key)
    visit = np.zeros((25, 2), dtype=np.int64)
    for noise in (0.0, 0.05):
        for i in range(n):
            direct = [np.zeros(n, dtype=np.int64), np.zeros(n), np.zeros(n), np.zeros(n)]
            celled = [np.zeros(n, dtype=np.int64), np.zeros(n), np.zeros(n), np.zeros(n)]
            k1 = sense_neighbours(i, px, py, cos_h, sin_h, d2, sensor_range, limit, noise, noise, 7, 3, *direct)
            k2 = sense_neighbours_cells(i, px, py, cos_h, sin_h, sensor_range, limit, noise, noise, 7, 3,
                                        h, start, coords, visit, *celled)
            assert k1 == k2
            for a, b in zip(direct, celled):
                assert np.array_equal(a[:k1], b[:k2])


def test_ir_readings_are_the_same():
    n = 150
    px, py, heading = lattice_and_random(4, n, 0.49)  # on the borders of cells of 2 r + trigger = 0.49 m
    px[:4], py[:4] = [0.12, 6.58, 3.3, 2.1], [3.0, 6.58, 3.9, 2.4]  # against walls, the barrier, a cylinder
    cos_h, sin_h = np.cos(heading), np.sin(heading)
    d2 = np.empty((n, n))
    pairwise_d2(px, py, d2)
    grid = build_proximity_grid(OBS2.arena_side, OBS2.cylinders, BOXES, ROBOT.radius + ROBOT.ir_trigger)
    h = 2 * ROBOT.radius + ROBOT.ir_trigger
    start, coords, key = new_sorted_cells(n)
    sort_cells(px, py, h, start, coords, key)
    visit = np.zeros((25, 2), dtype=np.int64)
    angles = ROBOT.ir_angle_array()
    ir_cos, ir_sin = np.cos(angles), np.sin(angles)
    near = np.zeros(n, dtype=np.int64)
    seen = 0
    for i in range(n):
        a, b = np.empty(4), np.empty(4)
        args = (ROBOT.radius, ir_cos, ir_sin, ROBOT.ir_trigger, ROBOT.ir_min_range, ROBOT.ir_max_range,
                OBS2.arena_side, OBS2.cylinders, BOXES, grid)
        cast_ir(i, px, py, cos_h, sin_h, d2, *args, a)
        cast_ir_cells(i, px, py, cos_h, sin_h, *args, h, start, coords, visit, near, b)
        assert np.array_equal(a, b)
        seen += int((a < ROBOT.ir_max_range).any())
    assert seen > 20  # the test casts against something


@pytest.mark.parametrize("seed, n, spread", [(5, 80, 0.6), (6, 300, 1.5), (7, 40, 0.3)])
def test_contacts_are_the_same(seed, n, spread):
    rng = np.random.default_rng(seed)
    centre = rng.uniform(1.0, 5.7, size=2)
    pts = np.clip(centre + rng.normal(0.0, spread, size=(n, 2)), 0.0, OBS2.arena_side)  # a heap, walls, obstacles
    pts[: n // 4] = np.round(pts[: n // 4] / 0.3) * 0.3  # exact cell-border positions and coincident robots
    movable = rng.uniform(size=n) > 0.2
    grid = build_proximity_grid(OBS2.arena_side, OBS2.cylinders, BOXES, ROBOT.radius)
    ax, ay = pts[:, 0].copy(), pts[:, 1].copy()
    bx, by = ax.copy(), ay.copy()
    resolve_contacts(ax, ay, movable, ROBOT.radius, OBS2.arena_side, OBS2.cylinders, BOXES, grid, 4)
    start, coords, key = new_sorted_cells(n)
    resolve_contacts_cells(bx, by, movable, ROBOT.radius, OBS2.arena_side, OBS2.cylinders, BOXES, grid, 4, start,
                           coords, key, np.zeros((2, n)), np.zeros(n, dtype=np.bool_))
    assert np.array_equal(ax, bx) and np.array_equal(ay, by)
    assert not (np.array_equal(ax, pts[:, 0]) and np.array_equal(ay, pts[:, 1]))  # something was pushed


def test_spread_without_the_matrix_is_exact_and_the_sampled_one_is_close():
    px, py, _ = lattice_and_random(8, 400, 0.3)
    failed = np.zeros(400, dtype=np.bool_)
    failed[::7] = True
    d2 = np.empty((400, 400))
    pairwise_d2(px, py, d2)
    working = np.zeros(400, dtype=np.int64)
    exact = mean_working_distance(d2, failed)
    assert spread_of_points(1, 2, px, py, failed, 0, working) == exact
    assert spread_of_points(1, 2, px, py, failed, 10 ** 6, working) == exact  # more pairs than there are
    sampled = [spread_of_points(1, step, px, py, failed, 4096, working) for step in range(20)]
    assert abs(np.mean(sampled) / exact - 1.0) < 0.01 and len(set(sampled)) == 20


def test_counter_layouts_keep_the_first_layout_and_stay_distinct_above_it():
    assert failure_counter(4096, 3, 4095) == 3 * 4096 + 4095
    assert noise_counter(1024, 5, 3, 9) == (5 * 1024 + 3) * 1024 + 9
    big = {failure_counter(10_000, p, i) for p in range(3) for i in range(10_000)}
    assert len(big) == 30_000
    noise = {noise_counter(2000, s, i, k) for s in range(3) for i in range(0, 2000, 7) for k in range(0, 2000, 13)}
    assert len(noise) == 3 * len(range(0, 2000, 7)) * len(range(0, 2000, 13))


def reference_start(seed, area, n, radius, clearance):
    """Place robots as the first start sampler did (all pairs): the reference."""
    from flocking_core.rng import STREAM_START, uniform
    width, height = area[2] - area[0] - 2 * radius, area[3] - area[1] - 2 * radius
    px: list[float] = []
    py: list[float] = []
    heading, counter = [], 0
    for i in range(n):
        for _ in range(10000):
            x = area[0] + radius + uniform(seed, STREAM_START, counter) * width
            y = area[1] + radius + uniform(seed, STREAM_START, counter + 1) * height
            counter += 2
            if all((x - a) ** 2 + (y - b) ** 2 >= (2 * radius + clearance) ** 2 for a, b in zip(px, py)):
                px.append(x)
                py.append(y)
                break
        heading.append(math.pi - 2 * math.pi * uniform(seed, STREAM_START, 1_000_000_000 + i))
    return np.array([px, py, heading]).T


def test_start_poses_are_those_of_the_all_pairs_sampler_and_large_swarms_fit_fast():
    crowded = world_from_dict({"name": "c", "arena_side": 6.7, "robots": 14,
                               "start_area": {"corner": [0, 0], "size": 1.3},
                               "goal_area": {"corner": [5.2, 5.2], "size": 1.5}})
    for seed in range(3):
        assert np.array_equal(start_poses(crowded, ROBOT, seed),
                              reference_start(seed, crowded.area_array("start"), 14, ROBOT.radius, 0.02))
    px, py, heading = np.zeros(10_000), np.zeros(10_000), np.zeros(10_000)
    assert sample_start_poses(1, np.array([0.0, 0.0, 47.4, 47.4]), 10_000, ROBOT.radius, 0.02, px, py, heading)
    with pytest.raises(ValueError, match="fits about"):
        start_poses(replace(crowded, robots=60), ROBOT, 0)


def test_a_world_of_ten_thousand_robots_loads_and_a_crowded_one_is_refused_at_once():
    big = world_from_dict({"name": "big", "arena_side": 212.0, "robots": 10_000,
                           "start_area": {"corner": [0, 0], "size": 47.4},
                           "goal_area": {"corner": [160, 160], "size": 47.4}})
    assert big.robots == 10_000
    with pytest.raises(SpecError, match="fits about"):
        BatchEngine(replace(big, start_area=(0.0, 0.0, 10.0, 10.0)))


def trials(world, cells, **spec):
    return BatchEngine(world, cells=cells).run([TrialSpec(seed=seed, **spec) for seed in range(6)])


@pytest.mark.parametrize("world, spec", [
    ("obs2", {"theta": 0.01, "timeout": 60.0, "record": True}),
    ("obs1", {"range_noise": 0.05, "bearing_noise": 0.05, "timeout": 40.0}),
    ("obs1", {"controller": "boids", "timeout": 40.0, "params": LDParams(N=9.0, M=3.0)}),
])
def test_engine_trials_are_identical_with_cells(world, spec):
    direct, celled = trials(world, False, **spec), trials(world, True, **spec)
    for a, b in zip(direct, celled):
        assert (a.T, a.D, a.I, a.C, a.failures) == (b.T, b.D, b.I, b.C, b.failures)
        assert np.array_equal(a.path_length, b.path_length)
        if a.trajectory is not None and b.trajectory is not None:
            assert np.array_equal(a.trajectory.poses, b.trajectory.poses)


def test_engine_trials_of_a_larger_swarm_are_identical_with_cells():
    world = world_from_dict({"name": "swarm", "arena_side": 12.0, "robots": 150,
                             "start_area": {"corner": [0, 0], "size": 4.0},
                             "goal_area": {"corner": [9, 9], "size": 3.0},
                             "cylinders": [{"x": 6.0, "y": 6.0, "radius": 0.5}, {"x": 4.5, "y": 7.0, "radius": 0.24}],
                             "segments": [{"start": [7.0, 4.0], "end": [9.0, 6.0], "thickness": 0.06}]})
    specs = [TrialSpec(seed=seed, theta=0.02, timeout=30.0, record=True) for seed in range(2)]
    for a, b in zip(BatchEngine(world, cells=False).run(specs), BatchEngine(world, cells=True).run(specs)):
        assert (a.T, a.D, a.I, a.C, a.failures) == (b.T, b.D, b.I, b.C, b.failures)
        assert a.trajectory is not None and b.trajectory is not None
        assert np.array_equal(a.trajectory.poses, b.trajectory.poses)
    # the sampled spread: the same on both paths, poses untouched, I within a few per cent of the exact one
    exact = BatchEngine(world, cells=True).run(specs[:1])[0]
    sampled = [BatchEngine(world, cells=c, spread_pairs=2000).run(specs[:1])[0] for c in (False, True)]
    assert sampled[0].I == sampled[1].I != exact.I and abs(sampled[0].I / exact.I - 1.0) < 0.02
    assert sampled[0].trajectory is not None and exact.trajectory is not None
    assert np.array_equal(sampled[0].trajectory.poses, exact.trajectory.poses)


def test_a_big_trial_with_its_robots_in_parallel_blocks_is_identical():
    """From ROBOT_BLOCK_ROBOTS robots, one trial on two threads runs its commands in blocks: the same trial."""
    world = world_from_dict({"name": "big", "arena_side": 30.0, "robots": ROBOT_BLOCK_ROBOTS,
                             "start_area": {"corner": [0, 0], "size": 21.0},
                             "goal_area": {"corner": [24, 24], "size": 6.0},
                             "cylinders": [{"x": 22.0, "y": 12.0, "radius": 0.5}]})
    spec = TrialSpec(seed=3, theta=0.05, timeout=4.0, record=True)
    one, two = (BatchEngine(world, threads=threads, spread_pairs=4096).run([spec])[0] for threads in (1, 2))
    assert (one.T, one.D, one.I, one.C, one.failures) == (two.T, two.D, two.I, two.C, two.failures)
    assert one.trajectory is not None and two.trajectory is not None
    assert np.array_equal(one.trajectory.poses, two.trajectory.poses)
