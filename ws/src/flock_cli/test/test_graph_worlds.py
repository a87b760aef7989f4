"""The user who starts a graph can run their own world file in it (issue 20: goals name allowed worlds only).

The trial manager accepts shipped worlds and files under its ``worlds_dir``; ``flock up``/``run-trial``/
``lab`` set it to the folder of ``--world`` when that is a file (or to ``--worlds-dir``), and send a
world file's absolute path in the goal. Command lines without ROS, then one ``flock run-trial
--world my.yaml --bring-up`` from the file's folder through the real graph.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from flock_bringup.graph import graph_commands
from flock_bringup.graph_config import GraphConfig
from flock_bringup.graph_options import graph_config
from flock_cli.cli import build_parser, main
from flock_cli.graph_cli import goal_world

TINY = Path(__file__).resolve().parents[4] / "tests" / "fixtures" / "tiny5.yaml"


def manager_params(config: GraphConfig) -> dict[str, str]:
    argv = graph_commands(config)["trial_manager"]
    return dict(arg.split(":=", 1) for arg in argv if ":=" in arg)


def test_a_world_file_makes_its_folder_the_managers_worlds_dir(tmp_path, monkeypatch):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "w.yaml").write_text(TINY.read_text())
    monkeypatch.chdir(tmp_path)
    params = manager_params(GraphConfig(world="mine/w.yaml"))
    assert params["world"] == str(tmp_path / "mine" / "w.yaml") and params["worlds_dir"] == str(tmp_path / "mine")
    params = manager_params(GraphConfig(world="mine/w.yaml", worlds_dir="."))
    assert params["worlds_dir"] == str(tmp_path)
    assert manager_params(GraphConfig(world="obs1"))["worlds_dir"] == "''"  # shipped worlds only
    assert goal_world("mine/w.yaml") == str(tmp_path / "mine" / "w.yaml") and goal_world("obs2") == "obs2"


def test_worlds_dir_reaches_every_graph_command_and_must_hold_the_world(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "w.yaml").write_text(TINY.read_text())
    (tmp_path / "other").mkdir()
    for command in ("up", "run-trial", "lab"):
        args = build_parser().parse_args([command, "--world", "w.yaml", "--worlds-dir", str(tmp_path)])
        assert graph_config(args, args.world).worlds_dir == str(tmp_path), command
        args = build_parser().parse_args([command, "--world", "w.yaml", "--worlds-dir", "other"])
        with pytest.raises(ValueError, match="is not under --worlds-dir"):
            graph_config(args, args.world)
    assert main(["up", "--world", "w.yaml", "--worlds-dir", "other"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the trial manager would refuse it" in err[0], err


def test_run_trial_with_my_world_file_through_the_graph(tmp_path, ros_env_factory):
    (tmp_path / "my.yaml").write_text(TINY.read_text())
    with ros_env_factory(61):
        result = subprocess.run([sys.executable, "-m", "flock_cli", "run-trial", "--world", "my.yaml", "--bring-up",
                                 "--theta", "0", "--timeout", "3", "--json"], cwd=tmp_path, env=dict(os.environ),
                                capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["graph"] == "started" and summary["T"] > 0 and summary["world"] == "my.yaml", summary
