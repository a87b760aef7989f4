"""``flock bench tracker`` on a few simulated seconds: the pipeline runs and scores both marker modes."""
from __future__ import annotations

import argparse

from flock_bench.tracker import add_tracker_arguments, bench_tracker


def test_bench_tracker_truth_detections_score_both_modes():
    parser = argparse.ArgumentParser()
    add_tracker_arguments(parser)
    figures = bench_tracker(parser.parse_args(["--detections", "truth", "--seconds", "4", "--fps", "15"]))
    for mode in ("position", "aruco"):
        run = figures[mode]
        assert run["frames"] == 60 and run["id_switches"] == 0 and run["tracks_lost"] == 0
        assert run["position_rmse_mm"] < 10.0 and run["mota"] == 1.0 and run["idf1"] == 1.0
        assert run["latency_ms_p99"] > 0.0


def test_bench_tracker_sweep_rows():
    parser = argparse.ArgumentParser()
    add_tracker_arguments(parser)
    args = parser.parse_args(["--detections", "truth", "--seconds", "2", "--sweep", "--modes", "position",
                              "--rates", "10", "--speeds", "1", "2"])
    rows = bench_tracker(args)["rows"]
    assert [(row["fps_camera"], row["speed"]) for row in rows] == [(10.0, 1.0), (10.0, 2.0)]
