"""Which world files a RunTrial goal may name, and what a rejection may say (issue 20).

A goal comes from anyone on the network: it names a shipped world, or a .yaml file under the trial
manager's ``worlds_dir`` ('' = shipped worlds only). Paths outside it (absolute, ``..``, symlinks
that resolve outside) are refused with one fixed text, and a refused world file's reason names the
field and the rule, never a value read from the file. Unit tests on ``spec_from_goal``, then one
test of the real trial manager process (no simulator: goals are judged on arrival).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Iterator

import pytest

from flocking_core.world.layout import WorldError
from flocking_interfaces.action import RunTrial
from trial_manager.goal import NOT_ALLOWED, spec_from_goal

SECRET = "hunter2-do-not-print"
WORLD = ("name: mine\narena_side: 5\nrobots: 3\nstart_area: {corner: [0, 0], size: 1.5}\n"
         "goal_area: {corner: [3, 3], size: 1}\n")
BAD_WORLDS = {  # file name: (text with the secret in it, the field the reason names)
    "name.yaml": (WORLD.replace("name: mine", f"name: [{SECRET}]"), "name: expected a non-empty string"),
    "side.yaml": (WORLD.replace("arena_side: 5", f"arena_side: {SECRET}"), "arena_side: expected a number"),
    "robots.yaml": (WORLD.replace("robots: 3", f"robots: {SECRET}"), "robots: expected an integer"),
    "corner.yaml": (WORLD.replace("[3, 3]", f"[{SECRET}, 3]"), "goal_area.corner[0]: expected a number"),
    "point.yaml": (WORLD.replace("[3, 3]", f"{SECRET}"), "goal_area.corner: expected a point"),
    "syntax.yaml": (WORLD + f"{SECRET}: [: :\n", "syntax.yaml: line 6, column 24: not valid YAML"),
    "tag.yaml": (WORLD + f"x: !{SECRET} 1\n", "not valid YAML"),
    "overlap.yaml": (WORLD.replace("[3, 3]", "[1, 1]"), "goal_area overlaps start_area"),
}


def goal(world: str = "") -> RunTrial.Goal:
    return RunTrial.Goal(world=world, seed=1)


@pytest.fixture
def folders(tmp_path: Path) -> dict[str, Path]:
    """worlds/ (mine.yaml, a symlink out, a symlink in, the bad worlds), secret.yaml beside it."""
    worlds, outside = tmp_path / "worlds", tmp_path / "secret.yaml"
    (worlds / "sub").mkdir(parents=True)
    (worlds / "mine.yaml").write_text(WORLD)
    (worlds / "sub" / "deep.yaml").write_text(WORLD)
    outside.write_text(f"name: [{SECRET}]\n")
    os.symlink(outside, worlds / "link_out.yaml")
    os.symlink(tmp_path, worlds / "sub" / "up")
    os.symlink(worlds / "mine.yaml", worlds / "link_in.yaml")
    for name, (text, _) in BAD_WORLDS.items():
        (worlds / name).write_text(text)
    return {"worlds": worlds, "outside": outside, "tmp": tmp_path}


def test_shipped_worlds_and_files_under_worlds_dir_are_accepted(folders):
    worlds = folders["worlds"]
    for worlds_dir in ("", str(worlds)):
        assert spec_from_goal(goal("obs2"), "obs1", 0, worlds_dir)[2] == "obs2"
        assert spec_from_goal(goal(), "obs1", 0, worlds_dir)[2] == "obs1"
    for name in (str(worlds / "mine.yaml"), "mine.yaml", "sub/deep.yaml", "link_in.yaml",
                 str(worlds / "sub/../mine.yaml")):
        _, world, loaded = spec_from_goal(goal(name), "obs1", 4, str(worlds))
        assert world.name == "mine" and world.robots == 4 and Path(loaded).is_absolute(), name
    assert spec_from_goal(goal(), str(worlds / "mine.yaml"), 0, str(worlds))[1].name == "mine"


def test_paths_outside_worlds_dir_are_refused_with_one_fixed_text(folders):
    worlds, outside, tmp = folders["worlds"], folders["outside"], folders["tmp"]
    here = str(worlds)
    refused = [(str(outside), here), ("../secret.yaml", here), (str(worlds / ".." / "secret.yaml"), here),
               ("sub/../../secret.yaml", here), ("link_out.yaml", here), ("sub/up/secret.yaml", here),
               ("/etc/passwd", here), ("../../../../etc/passwd", here), ("mine", here),
               (str(worlds / "mine.yaml"), ""), ("mine.yaml", ""), (str(outside), str(tmp / "worlds-not-there"))]
    for name, worlds_dir in refused:
        with pytest.raises(WorldError) as caught:
            spec_from_goal(goal(name), "obs1", 0, worlds_dir)
        assert str(caught.value) == NOT_ALLOWED, (name, worlds_dir)
    with pytest.raises(WorldError, match=NOT_ALLOWED):  # the default world obeys the same rule
        spec_from_goal(goal(), str(outside), 0, str(worlds))


@pytest.mark.parametrize("name", sorted(BAD_WORLDS))
def test_a_bad_world_file_is_refused_by_field_never_by_its_contents(folders, name):
    with pytest.raises(WorldError) as caught:
        spec_from_goal(goal(name), "obs1", 0, str(folders["worlds"]))
    reason = str(caught.value)
    assert BAD_WORLDS[name][1] in reason and SECRET not in reason, reason
    assert "\n" not in reason


def test_a_missing_file_under_worlds_dir_is_refused_by_name(folders):
    with pytest.raises(WorldError, match="does not exist"):
        spec_from_goal(goal("nope.yaml"), "obs1", 0, str(folders["worlds"]))


# ---------------------------------------------------------------------------- the real trial manager
@pytest.fixture
def manager(ros_env_factory, folders) -> Iterator[Any]:
    """Start the trial manager process with worlds_dir (no simulator, no LD nodes) and a TrialClient."""
    from trial_manager.client import TrialClient

    tmp = folders["tmp"]
    params = {"world": "obs1", "robots": 3, "worlds_dir": str(folders["worlds"]), "state_dir": str(tmp / "state"),
              "use_sim_time": "true"}
    args = [a for name, value in params.items() for a in ("-p", f"{name}:={value}")]
    with ros_env_factory(43), open(tmp / "tm.log", "w", encoding="utf-8") as log:
        proc = subprocess.Popen([sys.executable, "-m", "trial_manager.manager_node", "--ros-args", *args],
                                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        client = TrialClient(timeout=60.0)
        try:
            assert client.action.wait_for_server(timeout_sec=90.0), (tmp / "tm.log").read_text()
            yield client
        finally:
            client.close()
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
                try:
                    proc.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait(timeout=10)


def test_the_trial_manager_refuses_outside_files_and_never_echoes_a_file(manager, folders):
    from trial_manager.client import TrialRejected

    worlds = folders["worlds"]
    cases = [(str(folders["outside"]), NOT_ALLOWED), ("../secret.yaml", NOT_ALLOWED), ("link_out.yaml", NOT_ALLOWED),
             ("side.yaml", "arena_side: expected a number"), ("syntax.yaml", "line 6, column 24: not valid YAML"),
             ("overlap.yaml", "goal_area overlaps start_area")]
    for name, reason in cases:
        with pytest.raises(TrialRejected) as caught:
            manager.run_trial(world=name, seed=1, timeout=5.0)
        text = str(caught.value)
        assert text.startswith("goal rejected: ") and reason in text and SECRET not in text, (name, text)
    future = manager.action.send_goal_async(goal(str(worlds / "mine.yaml")))  # allowed: accepted
    deadline = time.monotonic() + 30.0
    while not future.done() and time.monotonic() < deadline:
        manager.executor.spin_once(timeout_sec=0.1)
    assert future.done() and future.result().accepted
