"""World and robot files: every shipped world loads; malformed files give one error naming the field."""
import pytest
import yaml

from flocking_core.world.layout import WorldError, list_worlds, load_world

GOOD = {
    "name": "tiny", "arena_side": 4.0, "robots": 3,
    "start_area": {"corner": [0.0, 0.0], "size": 1.0}, "goal_area": {"corner": [3.0, 3.0], "size": 1.0},
    "cylinders": [{"x": 2.0, "y": 2.0, "radius": 0.2}],
    "segments": [{"start": [1.0, 3.0], "end": [2.0, 3.0], "thickness": 0.05}],
}


def write(tmp_path, data):
    path = tmp_path / "world.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("name", list_worlds())
def test_every_shipped_world_loads(name):
    world = load_world(name)
    expected = {"obs1": (10, 6.7), "obs2": (10, 6.7), "real": (10, 6.7), "swarm1000": (1000, 40.0)}.get(name)
    assert world.name == name and world.robots >= 1
    if expected is not None:  # the paper's worlds and the big-swarm world
        assert (world.robots, world.arena_side) == (expected[0], pytest.approx(expected[1]))
    assert world.cylinders.shape[1] == 3 and world.segments.shape[1] == 5


def test_shipped_worlds_are_the_papers():
    assert {"obs1", "obs2", "real"} <= set(list_worlds())
    assert len(load_world("obs2").segments) == 3 and len(load_world("obs1").segments) == 0
    assert len(load_world("real").cylinders) == 1


def test_a_user_world_file_loads(tmp_path):
    world = load_world(write(tmp_path, GOOD))
    assert world.name == "tiny" and world.goal_centre == (3.5, 3.5)


@pytest.mark.parametrize("change, message", [
    (lambda d: d.pop("arena_side"), "missing key 'arena_side'"),
    (lambda d: d.update(robots="ten"), "robots: expected an integer"),
    (lambda d: d.update(arena_side="big"), "arena_side: expected a number"),
    (lambda d: d["cylinders"][0].update(x=3.95), r"cylinders\[0\].*outside the 4.0 m arena"),
    (lambda d: d["cylinders"][0].update(x=0.5, y=0.5), r"cylinders\[0\].*overlaps the start area"),
    (lambda d: d["cylinders"][0].pop("radius"), r"cylinders\[0\]: missing key 'radius'"),
    (lambda d: d["segments"][0].update(end=[5.0, 3.0]), r"segments\[0\].*outside the 4.0 m arena"),
    (lambda d: d["segments"][0].update(start="here"), r"segments\[0\].start: expected a point"),
    (lambda d: d["start_area"].update(size=5.0), r"start_area"),
    (lambda d: d["goal_area"].update(corner=[float("nan"), 1.0]), r"goal_area.corner\[0\]: must be finite"),
])
def test_malformed_worlds_name_the_field(tmp_path, change, message):
    data = yaml.safe_load(yaml.safe_dump(GOOD))
    change(data)
    with pytest.raises(WorldError, match=message):
        load_world(write(tmp_path, data))


def test_not_yaml_unknown_world_and_missing_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: [unclosed\n")
    with pytest.raises(WorldError, match="not valid YAML"):
        load_world(str(path))
    with pytest.raises(WorldError, match="unknown world 'moon'.*obs1"):
        load_world("moon")
    with pytest.raises(WorldError, match="does not exist"):
        load_world(str(tmp_path / "none.yaml"))
