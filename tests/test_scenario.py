"""Scenario loading: defaults, overrides, and fuzzed input never escaping as anything but
ScenarioError."""

import math
import os

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nbo_casadi.scenario import KEYS, ScenarioError, parse_scenario, replace

from .conftest import SCENARIOS

BASE = yaml.safe_load((SCENARIOS / "two_uav.yaml").read_text())
FLIGHT = yaml.safe_load((SCENARIOS / "two_uav_flight.yaml").read_text())


def test_resolved_values_and_units(two_uav):
    assert two_uav.n_uavs == 2 and two_uav.n_targets == 2
    assert two_uav.phi_max == pytest.approx(math.pi / 4)
    assert two_uav.uav_states[0][3] == pytest.approx(math.pi / 2)  # heading_deg 90 -> north
    assert two_uav.bearing_std == pytest.approx(0.01 * math.pi)
    d = two_uav.to_dict()
    assert set(d["planner"]) == {k.split(".")[1] for k in KEYS if k.startswith("planner.")}


def test_defaults_fill_missing_keys():
    sc = parse_scenario({"uavs": BASE["uavs"], "targets": BASE["targets"]})
    assert sc.horizon == KEYS["planner.horizon"].default == 6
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
    [k.split(".") for k in KEYS]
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


def test_the_key_table_in_the_docs_is_the_declarations():
    """docs/scenario_keys.md is generated from the declarations: regenerate it with
    ``python -m nbo_casadi.scenario > docs/scenario_keys.md`` when a key changes."""
    from nbo_casadi.scenario import keys_markdown

    from .conftest import ROOT

    assert (ROOT / "docs" / "scenario_keys.md").read_text() == keys_markdown()
    for path in KEYS:
        assert f"| `{path}` |" in keys_markdown()


def _other_value(k, now):
    """An admissible value of key ``k`` other than ``now``."""
    if k.choices is not None:
        return next(c for c in k.choices if c != now)
    if k.type is bool:
        return not now
    if k.type is str:
        return now + "x"
    if k.type is tuple:
        return [v + 1.0 for v in now]
    lo, hi = k.bounds
    value = now + 1 if k.type is int else (now * 1.25 if now else 0.5)
    return value if value < hi else (now + lo) / 2


BOOKED = {"network.delay_steps", "network.loss_probability", "planner.delay_aware"}


@pytest.mark.parametrize("path", [p for p in KEYS if p not in BOOKED])
def test_a_key_changes_the_model_key_exactly_when_declared_to(path):
    """model_key() holds the keys declared ``model=True`` and no other; every key reaches
    its field (the resolved file holds the new value)."""
    data = BASE
    if path == "world.dynamics":  # JSBSim flies only what its aircraft can: the flight scene
        from nbo_casadi.flight.fdm import missing

        if why := missing():
            if os.environ.get("NBO_REQUIRE_JSBSIM") == "1":
                pytest.fail(f"{why}, but NBO_REQUIRE_JSBSIM=1 says it is installed")
            pytest.skip(why)
        data = {**FLIGHT, "world": {"dynamics": "kinematic"}}
    # clutter falls over the footprint: it needs a range limit, in both
    fixed = {"uav.min_separation": 0.0}
    if path == "sensor.clutter_rate":
        fixed["sensor.max_range"] = 500.0
    if path == "planner.plan_rounds":  # rounds exchange broadcast plans: shared plans
        fixed["planner.coordination"] = "shared"
    base = parse_scenario(data, "b.yaml", fixed)
    k = KEYS[path]
    if k.choices is not None and len(k.choices) == 1:  # one choice (world.aircraft): no other
        section, _, sub = path.rpartition(".")
        assert not k.model and base.to_dict()[section][sub] == k.choices[0]
        return
    section, _, sub = path.rpartition(".")
    value = _other_value(k, (base.to_dict()[section] if section else base.to_dict())[sub])
    if path == "uav.min_separation":
        value = 25.0
    if path in ("n_uavs", "n_targets"):
        value = 2  # the count that is listed (the file declares it already)
    changed = parse_scenario(data, "b.yaml", {**fixed, path: value})
    assert (changed.to_dict()[section] if section else changed.to_dict())[sub] == value
    assert (changed.model_key() != base.model_key()) == k.model, path
    assert changed != base or path in ("n_uavs", "n_targets")


def test_the_booked_network_keys_reach_the_model_key_through_the_booking():
    base = parse_scenario(BASE, "b.yaml")
    late = replace(base, **{"network.delay_steps": 2})
    lossy = replace(base, **{"network.loss_probability": 0.2})
    assert late.model_key() != base.model_key() != lossy.model_key()
    unaware = {"planner.delay_aware": False}
    assert replace(late, **unaware).model_key() == replace(lossy, **unaware).model_key()
    assert replace(base, **unaware).model_key() == base.model_key()


def test_degrees_in_the_file_are_radians_in_the_fields():
    sc = parse_scenario(BASE, "b.yaml", {"uav.bank_max_deg": 30.0})
    assert sc.phi_max == pytest.approx(math.radians(30.0))
    assert sc.to_dict()["uav"]["bank_max_deg"] == 30.0
    assert dict(sc.solver) == {
        k.partition(".")[2]: KEYS[k].default for k in KEYS if k.startswith("solver.")
    }
