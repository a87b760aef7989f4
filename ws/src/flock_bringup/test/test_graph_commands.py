"""One graph configuration, one place that makes node command lines: ``graph_commands`` and ``robot_command``."""
from __future__ import annotations

import argparse

import pytest

from flock_bringup.graph import graph_commands, robot_command
from flock_bringup.graph_config import GraphConfig
from flock_bringup.graph_options import add_graph_options, graph_config


def params(argv: list[str]) -> dict[str, str]:
    """Return the ``-p name:=value`` parameters of a command line."""
    return dict(argv[i + 1].split(":=", 1) for i, word in enumerate(argv) if word == "-p")


def test_the_graph_options_make_the_graph_config_flock_up_starts() -> None:
    parser = argparse.ArgumentParser()
    add_graph_options(parser)
    args = parser.parse_args(["--robots", "4", "--mode", "realtime", "--dt", "0.2", "--ld-processes", "2"])
    config = graph_config(args, "obs1")
    assert (config.robots, config.mode, config.dt, config.ld_processes) == (4, "realtime", 0.2, 2)
    commands = graph_commands(config)
    assert {"swarm_sim", "trial_manager", "ld_nodes_0", "ld_nodes_1"} <= set(commands)
    assert params(commands["swarm_sim"])["dt"] == "0.2"
    assert "time_scale" not in params(commands["swarm_sim"])  # 1.0: the simulator's default, not set


def test_time_scale_and_ld_timing_reach_the_nodes() -> None:
    config = GraphConfig(robots=3, mode="realtime", time_scale=5.0, companion_wait=0.03, max_sensing_age=0.3)
    commands = graph_commands(config)
    assert params(commands["swarm_sim"])["time_scale"] == "5.0"
    ld = params(commands["ld_nodes"])
    assert (ld["companion_wait"], ld["max_sensing_age"]) == ("0.03", "0.3")
    assert "companion_wait" not in params(graph_commands(GraphConfig(robots=3))["ld_nodes"])


def test_robot_command_is_flock_robot_with_the_graphs_timing() -> None:
    config = GraphConfig(companion_wait=0.03, max_sensing_age=0.3)
    argv = robot_command(config, 7, "10.0.0.1:11811")
    assert argv[1:] == ["-m", "flock_cli", "robot", "--id", "7", "--discovery-server", "10.0.0.1:11811",
                        "--companion-wait", "0.03", "--max-sensing-age", "0.3"]
    assert robot_command(GraphConfig(companion_wait=0.0), 0, "h:1", sim_time=True)[-3:] == [
        "--companion-wait", "0", "--use-sim-time"]


def test_an_unknown_sensing_mode_is_an_error_naming_it() -> None:
    with pytest.raises(ValueError, match="camera"):
        graph_commands(GraphConfig(robots=2, sensing="camera"))
