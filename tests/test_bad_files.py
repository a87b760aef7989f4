"""Bad files through the real command line (issue 20): one line naming the file, status 2, no traceback.

- A world whose goal area overlaps its start area is refused on load (it would score C 0, T 0 s).
- A YAML syntax error in any of the project's files (world, LD parameters, robot settings, robot
  model, experiment, camera calibration) is one line: file, line, column and the parser's problem,
  without the parser's context block.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

GOOD_WORLD = ("name: w\narena_side: 5\nrobots: 3\nstart_area: {corner: [0, 0], size: 1.5}\n"
              "goal_area: {corner: [3, 3], size: 1}\n")
BROKEN = "name: w\narena_side: 5\nrobots: [3\nstart_area: {corner: [0, 0], size: 1}\n"  # ']' never comes
BROKEN_AT = "line 4, column 11"  # where the parser gives up: the ':' inside the unclosed flow sequence


def flock(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "flock_cli", *args], capture_output=True, text=True, timeout=120)


def one_line(result: subprocess.CompletedProcess[str], *needles: str) -> str:
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert all(needle in lines[0] for needle in needles), lines[0]
    return lines[0]


@pytest.mark.parametrize("goal", ["{corner: [1, 1], size: 1}", "{corner: [0, 0], size: 1.5}",
                                  "{corner: [0.2, 0.2], size: 0.5}"])
def test_a_goal_area_over_the_start_area_is_refused(tmp_path, goal):
    world = tmp_path / "overlap.yaml"
    world.write_text(GOOD_WORLD.replace("{corner: [3, 3], size: 1}", goal))
    one_line(flock("trial", "--world", str(world), "--trials", "1"), str(world), "goal_area", "start_area", "overlaps")


def test_a_goal_area_touching_the_start_area_is_a_world(tmp_path):
    from flocking_core.world.layout import load_world

    world = tmp_path / "touching.yaml"
    world.write_text(GOOD_WORLD.replace("{corner: [3, 3], size: 1}", "{corner: [1.5, 0], size: 1}"))
    assert load_world(str(world)).goal_area == (1.5, 0.0, 2.5, 1.0)


def _camera_info(tmp_path: Path) -> list[str]:
    return ["calibrate", "--camera-info", str(tmp_path / "bad.yaml"), "--points", str(tmp_path / "points.yaml"),
            "--out", str(tmp_path / "cal.yaml")]


@pytest.mark.parametrize("what, argv", [
    ("world", lambda d: ["trial", "--world", str(d / "bad.yaml"), "--trials", "1"]),
    ("LD parameters", lambda d: ["trial", "--params", str(d / "bad.yaml"), "--trials", "1"]),
    ("experiment", lambda d: ["optimize", "--experiment", str(d / "bad.yaml"), "--db", str(d / "r.sqlite")]),
    ("robot settings", lambda d: ["robot", "--id", "0", "--config", str(d / "bad.yaml")]),
    ("robot model", lambda d: ["robot", "--id", "0", "--robot-model", str(d / "bad.yaml")]),
    ("camera calibration", _camera_info),
])
def test_a_yaml_syntax_error_is_one_line_with_file_line_and_column(tmp_path, what, argv):
    (tmp_path / "bad.yaml").write_text(BROKEN)
    line = one_line(flock(*argv(tmp_path)), f"{tmp_path / 'bad.yaml'}: {BROKEN_AT}: not valid YAML: ")
    assert "while parsing" not in line and "in \"" not in line, line  # no context block, no second mark
    assert not (tmp_path / "r.sqlite").exists()


def test_a_file_that_is_not_text_is_one_line(tmp_path):
    world = tmp_path / "picture.yaml"
    world.write_bytes(b"name: w\n\x89PNG\r\n\x1a\n\xff\xfe")
    one_line(flock("trial", "--world", str(world), "--trials", "1"), str(world), "line 2", "not UTF-8 text")
