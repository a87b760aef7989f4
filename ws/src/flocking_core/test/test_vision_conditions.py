"""Viewing conditions as data: the shipped file loads, renders deterministically, and malformed files are refused."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flocking_core.checks import ModelError
from flocking_core.ld.robot import load_robot
from flocking_core.vision.conditions import conditions_from_dict, load_conditions
from flocking_core.vision.render import Renderer
from flocking_core.world.layout import load_world

NEEDED = ("default", "dim_uneven", "tilted_wide_lens", "tiled_scuffed", "strong_blur", "jpeg_q50", "arm_crossing",
          "worst_case")


def test_shipped_conditions_load_with_what_a_lab_varies() -> None:
    conditions = load_conditions()
    assert all(name in conditions for name in NEEDED)
    wide = conditions["tilted_wide_lens"].camera
    assert (wide.mount_height, wide.tilt_deg, wide.k1) == (3.2, 15.0, -0.2)
    dim = conditions["dim_uneven"].render_config("position")
    assert dim.light <= 0.5 and dim.bayer and dim.light_change > 0
    arm = conditions["arm_crossing"].occlusion
    assert arm is not None and arm.velocity != (0.0, 0.0)
    assert conditions["jpeg_q50"].render_config("aruco").jpeg_quality == 50


def test_worst_case_renders_deterministically_and_dim() -> None:
    condition = load_conditions()["worst_case"]
    world = load_world("obs1")
    camera = condition.camera.camera(world.arena_side, 480, 270)
    renderer = Renderer(world, load_robot(), camera, condition.render_config("position", seed=2))
    poses = np.array([[1.0, 1.0, 0.0], [3.0, 3.0, 1.0]])
    a, b = renderer.render(poses, frame=40), renderer.render(poses, frame=40)
    assert a is not None and b is not None and np.array_equal(a, b)
    assert float(np.median(a)) < 25  # a dim floor


@pytest.mark.parametrize("data, message", [
    ([1, 2], "expected a mapping"),
    ({"condition": {}}, "condition: unknown key"),
    ({"conditions": {}}, "no condition"),
    ({"conditions": {"x": {"render": {"brightness": 1.0}}}}, r"conditions\.x\.render\.brightness: unknown render"),
    ({"conditions": {"x": {"render": {"light": "dim"}}}}, r"x\.render\.light: expected a number"),
    ({"conditions": {"x": {"render": {"jpeg_quality": 50.5}}}}, r"x\.render\.jpeg_quality: expected an integer"),
    ({"conditions": {"x": {"render": {"bayer": 1}}}}, r"x\.render\.bayer: expected true or false"),
    ({"conditions": {"x": {"render": {"light": 9.0}}}}, r"x\.render: render config: light: 9.0 is outside"),
    ({"conditions": {"x": {"camera": {"height": 3.0}}}}, r"x\.camera\.height: unknown camera setting"),
    ({"conditions": {"x": {"camera": {"tilt_deg": 80}}}}, r"x\.camera\.tilt_deg: 80.0 is outside"),
    ({"conditions": {"x": {"occlusion": {"rect": [1, 1, 0, 2]}}}}, r"x\.occlusion\.rect: expected x_min < x_max"),
    ({"conditions": {"x": {"occlusion": {"rect": [0, 0, 1, 1], "speed": 2}}}}, r"x\.occlusion\.speed: unknown"),
    ({"conditions": {"x": {"lens": {}}}}, r"x\.lens: unknown part"),
    ({"conditions": {"bad name": {}}}, "condition names are words"),
])
def test_malformed_conditions_are_refused_in_one_line(data: object, message: str) -> None:
    with pytest.raises(ModelError, match=message) as error:
        conditions_from_dict(data, "lab.yaml")
    assert "\n" not in str(error.value) and str(error.value).startswith("lab.yaml")


def test_malformed_file_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "conditions.yaml"
    path.write_text("conditions:\n  dim: {render: {light: [0.3]}}\n")
    with pytest.raises(ModelError, match=r"conditions.yaml: conditions\.dim\.render\.light: expected a number"):
        load_conditions(path)
    path.write_text("conditions: {dim: {render: {light: 0.3}\n")
    with pytest.raises(ModelError, match="not valid YAML"):
        load_conditions(path)
