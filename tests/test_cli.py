"""The flock command: useful output, a picture, and one clear line (never a traceback) for user mistakes."""
import json
import subprocess
import sys

import pytest

from flock_cli.cli import main


def flock(*args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "flock_cli", *args], capture_output=True, text=True, timeout=timeout)


def test_help_lists_the_subcommands():
    result = flock("--help")
    assert result.returncode == 0
    for command in ("trial", "bench", "worlds", "optimize", "report"):
        assert command in result.stdout
    assert "--theta" in flock("trial", "--help").stdout


def test_trial_statistics_as_json():
    result = flock("trial", "--world", "obs1", "--theta", "0", "--trials", "20", "--seed", "1", "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["trials"] == 20 and 0.0 <= summary["completion_rate"] <= 1.0 and summary["cost_mean"] > 0


def test_single_trial_with_a_picture(tmp_path):
    picture = tmp_path / "trial.png"
    result = flock("trial", "--world", "obs2", "--theta", "0.01", "--trials", "1", "--seed", "3", "--timeout", "60",
                   "--plot", str(picture))
    assert result.returncode == 0, result.stderr
    assert "cost C" in result.stdout and picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("args, message", [
    (["trial", "--world", "atlantis"], "unknown world 'atlantis'"),
    (["trial", "--theta", "1.5"], "theta"),
    (["trial", "--theta", "nan"], "theta"),
    (["trial", "--set", "V=9"], "V=9.0 is outside"),
    (["trial", "--set", "N=nan"], "N must be finite"),
    (["trial", "--set", "Q=1"], "unknown LD parameter"),
    (["trial", "--trials", "0"], "--trials"),
    (["trial", "--trials", "2", "--plot", "x.png"], "--plot"),
    (["trial", "--params", "missing.yaml"], "cannot read"),
])
def test_user_mistakes_give_one_clear_line(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("text, message", [
    ("name: w\narena_side: 5\nrobots: 3\nstart_area: {corner: [0, 0], size: 1}\n", "missing key 'goal_area'"),
    ("name: w\narena_side: five\n", "arena_side: expected a number"),
    ("name: w\narena_side: 5\nrobots: 3\nstart_area: {corner: [0, 0], size: 1}\ngoal_area: {corner: [4, 4], size: 1}\n"
     "cylinders: [{x: 7, y: 2, radius: 0.2}]\n", "cylinders[0]"),
    ("{{{", "not valid YAML"),
])
def test_malformed_world_files(tmp_path, text, message, capsys):
    path = tmp_path / "world.yaml"
    path.write_text(text)
    assert main(["trial", "--world", str(path), "--trials", "1"]) == 2
    assert message in capsys.readouterr().err


def test_bad_parameter_file_type(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text("V: fast\n")
    result = flock("trial", "--params", str(path), "--trials", "1")
    assert result.returncode == 2 and "V must be a number" in result.stderr and "Traceback" not in result.stderr
