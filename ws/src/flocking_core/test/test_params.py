"""LD parameter validation: every bad value is refused with a message naming the parameter."""
import math

import pytest

from flocking_core.ld.params import DEFAULT_GRIDS, PARAM_BOUNDS, PARAM_NAMES, LDParams, ParameterError, load_params_yaml


@pytest.mark.parametrize("name, value", [("V", 1.0), ("N", -1), ("N", 2.5), ("C", math.nan), ("M", math.inf),
                                         ("K0", "fast"), ("P", None), ("K2", True)])
def test_bad_values_are_refused_naming_the_parameter(name, value):
    with pytest.raises(ParameterError, match=name):
        LDParams.default().replace(**{name: value})


def test_unknown_parameter_in_a_mapping():
    with pytest.raises(ParameterError, match="unknown LD parameter.*Q"):
        LDParams.from_mapping({"Q": 1.0})


def test_grids_lie_inside_bounds_and_defaults_validate():
    for name in PARAM_NAMES:
        low, high = PARAM_BOUNDS[name]
        assert DEFAULT_GRIDS[name] and all(low <= v <= high for v in DEFAULT_GRIDS[name])
    assert LDParams.from_array(LDParams.default().as_array()) == LDParams.default()


def test_parameter_file_errors(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("V: [1, 2\n")
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_params_yaml(str(bad))
    bad.write_text("V: 0.5\n")
    with pytest.raises(ParameterError, match="bad.yaml.*V=0.5"):
        load_params_yaml(str(bad))
    with pytest.raises(ParameterError, match="cannot read"):
        load_params_yaml(str(tmp_path / "missing.yaml"))
    good = tmp_path / "good.yaml"
    good.write_text("N: 0\nP: 2.0\n")
    assert load_params_yaml(str(good)) == LDParams.default().replace(N=0, P=2.0)
