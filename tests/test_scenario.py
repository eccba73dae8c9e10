"""Scenario loading: defaults, overrides, and fuzzed input never escaping as anything but
ScenarioError."""

import math

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nbo_casadi.scenario import SCHEMA, ScenarioError, parse_scenario, replace

from .conftest import SCENARIOS

BASE = yaml.safe_load((SCENARIOS / "two_uav.yaml").read_text())


def test_resolved_values_and_units(two_uav):
    assert two_uav.n_uavs == 2 and two_uav.n_targets == 2
    assert two_uav.phi_max == pytest.approx(math.pi / 4)
    assert two_uav.uav_states[0][3] == pytest.approx(math.pi / 2)  # heading_deg 90 -> north
    assert two_uav.bearing_std == pytest.approx(0.01 * math.pi)
    d = two_uav.to_dict()
    assert set(d["planner"]) == {k.split(".")[1] for k in SCHEMA if k.startswith("planner.")}


def test_defaults_fill_missing_keys():
    sc = parse_scenario({"uavs": BASE["uavs"], "targets": BASE["targets"]})
    assert sc.horizon == SCHEMA["planner.horizon"][1] == 6
    assert sc.comm_range == 1500.0


def test_replace_validates_again(two_uav):
    assert replace(two_uav, **{"planner.beta": 50}).beta == 50.0
    with pytest.raises(ScenarioError, match="'planner.beta'"):
        replace(two_uav, **{"planner.beta": -2})
    assert replace(two_uav, steps=5).to_dict()["steps"] == 5


junk = st.recursive(
    st.none() | st.booleans() | st.integers(-10, 10**6) | st.floats() | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=6,
)
paths = st.sampled_from(
    [k.split(".") for k in SCHEMA]
    + [["uavs"], ["targets"], ["uavs", 0], ["targets", 0, "vx"], ["planner"], ["new_key"]]
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(paths, junk), min_size=1, max_size=3))
def test_fuzzed_scenarios_fail_only_with_scenario_error(mutations):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    for path, value in mutations:
        target = data
        for key in path[:-1]:
            if isinstance(target, dict):
                target = target.setdefault(key, {})
            elif isinstance(target, list) and isinstance(key, int) and key < len(target):
                target = target[key]
            else:
                break
        else:
            if isinstance(target, dict):
                target[path[-1]] = value
            elif isinstance(target, list) and isinstance(path[-1], int) and target:
                target[0] = value
    try:
        sc = parse_scenario(data, "fuzz.yaml")
    except ScenarioError as exc:
        assert str(exc).startswith("fuzz.yaml: ")
    else:  # whatever was accepted is usable: the numbers are in range
        assert sc.v_min < sc.v_max and sc.horizon >= 1 and sc.T > 0
        assert all(math.isfinite(v) for u in sc.uav_states for v in u)


def test_far_start_scene_is_two_uav_with_the_uavs_further_south():
    from nbo_casadi.scenario import load_scenario

    base = load_scenario(SCENARIOS / "two_uav.yaml").to_dict()
    far = load_scenario(SCENARIOS / "two_uav_far_start.yaml").to_dict()
    assert [u["y"] for u in far["uavs"]] == [-600.0, -600.0]
    for u in far["uavs"]:
        u["y"] = -300.0
    for key in ("name", "description"):
        base.pop(key), far.pop(key)
    assert far == base


def test_numbers_with_an_exponent_are_numbers_in_files_and_set(tmp_path):
    """1e6 and 1.0e6 are floats (YAML 1.2; PyYAML's YAML 1.1 reads them as strings), in a
    scenario file and in a --set value; ints, hex and words stay what they were."""
    from nbo_casadi.scenario import load_scenario, parse_set, yaml_load

    text = (SCENARIOS / "two_uav.yaml").read_text()
    text = text.replace("comm_range: 1500.0", "comm_range: 1.5e3")
    assert "1.5e3" in text
    path = tmp_path / "exp.yaml"
    path.write_text(text)
    over = parse_set(["planner.budget_beta_max=1e6", "planner.comm_budget=2.5E-1"])
    sc = load_scenario(path, over)
    assert sc.comm_range == 1500.0
    assert sc.budget_beta_max == 1e6 and sc.comm_budget == 0.25
    assert [yaml_load(t) for t in ("12", "1_000", "0x10", "1e", "abc")] == [
        12,
        1000,
        16,
        "1e",
        "abc",
    ]
