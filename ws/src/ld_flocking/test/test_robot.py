"""The robot model file: the shipped Moorebot loads; a malformed file names the field."""
import pytest
import yaml

from ld_flocking.robot import ModelError, load_robot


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
