"""The robot model file: the shipped Moorebot loads; a malformed file names the field."""
from pathlib import Path

import pytest
import yaml

from flocking_core.ld.robot import ModelError, load_robot


def test_robot_model_loads_and_validates(tmp_path):
    robot = load_robot()
    assert robot.radius == pytest.approx(0.12) and len(robot.ir_angles) == 4
    path = tmp_path / "bot.yaml"
    path.write_text(yaml.safe_dump({"name": "bot", "radius": 0.1, "wheel_base": 0.1, "max_wheel_speed": 0.2,
                                    "avoid_speed": 0.1, "ir": {"angles_deg": [10, -10], "min_range": 0.1,
                                                               "max_range": 0.8, "trigger_distance": 0.2}}))
    with pytest.raises(ModelError, match="angles_deg: expected a list of 4"):
        load_robot(str(path))


def test_unknown_robot_model():
    with pytest.raises(ModelError, match="unknown robot 'tank'.*moorebot"):
        load_robot("tank")


def test_avoid_hold_spin_flag(tmp_path):
    robots = Path(__file__).resolve().parents[1] / "flocking_core" / "ld" / "robots"
    shipped = yaml.safe_load((robots / "moorebot.yaml").read_text())
    assert load_robot().avoid_hold_spin is True
    for value, ok in ((True, True), (False, True), ("yes", False), (1, False)):
        path = tmp_path / "bot.yaml"
        path.write_text(yaml.safe_dump(dict(shipped, avoid_hold_spin=value)))
        if ok:
            assert load_robot(str(path)).avoid_hold_spin is value
        else:
            with pytest.raises(ModelError, match="avoid_hold_spin: expected true or false"):
                load_robot(str(path))
